import sys

from wncs.cli import main

sys.exit(main())
