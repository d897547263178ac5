"""`python -m sim`: run the SITL from the command line."""

import sys

from .cli import main

sys.exit(main())
