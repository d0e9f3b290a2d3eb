"""``python -m furuta``: the command line."""

import sys

from furuta.cli import main

if __name__ == "__main__":
    sys.exit(main())
