import sys

from limbtrack.cli import main

sys.exit(main())
