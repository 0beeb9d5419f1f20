import sys

from rctc.cli import main

sys.exit(main())
