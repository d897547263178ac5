import sys

from ras_mav.cli.main import main

sys.exit(main())
