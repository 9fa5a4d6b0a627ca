import sys

from nkauto.cli import main

sys.exit(main())
