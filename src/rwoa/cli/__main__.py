"""``python -m rwoa.cli``: the ``rwoa`` command."""

import sys

from rwoa.cli import main

if __name__ == "__main__":
    sys.exit(main())
