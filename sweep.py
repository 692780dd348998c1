"""The sweep program (``python sweep.py --help``): :mod:`agents.cli.sweep`."""

import sys

from agents.cli.sweep import main

if __name__ == "__main__":
    sys.exit(main())
