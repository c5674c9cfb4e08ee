import sys

from omnideep.cli import main

sys.exit(main())
