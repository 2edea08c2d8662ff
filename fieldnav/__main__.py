import sys

from fieldnav.apps.cli import main

sys.exit(main())
