"""python -m qrm_toolchain: the ``qrm`` command."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
