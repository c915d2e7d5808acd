import sys

from team.cli import main

sys.exit(main())
