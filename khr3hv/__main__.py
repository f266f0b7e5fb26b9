"""`python -m khr3hv`: the `khr3hv` command (khr3hv.cli)."""

import sys

from khr3hv.cli import main

sys.exit(main())
