"""``python -m cmd_drake``: the `cmd_drake.cli` command line."""

import sys

from cmd_drake.cli import main

if __name__ == "__main__":
    sys.exit(main())
