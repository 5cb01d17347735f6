"""Allow `python -m tdcr`."""

import sys

from tdcr.cli import main

sys.exit(main())
