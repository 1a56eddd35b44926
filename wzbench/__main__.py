import sys

from wzbench.cli import main

sys.exit(main())
