import sys

from ramvo.cli import main

sys.exit(main())
