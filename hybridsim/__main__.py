import sys

from hybridsim.app.cli import main

sys.exit(main())
