"""`python -m khr3hv.cli`, kept from when khr3hv.cli was one module: the same
as `python -m khr3hv`."""

import sys

from khr3hv.cli import main

sys.exit(main())
