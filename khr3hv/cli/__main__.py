"""`python -m khr3hv.cli`, as `python -m khr3hv` (the spelling of earlier
versions, where khr3hv.cli was one module)."""

import sys

from khr3hv.cli import main

sys.exit(main())
