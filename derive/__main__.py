"""python -m qrm_toolchain.derive: an alias of ``qrm derive`` (derive/commands.py)."""

import sys

from .commands import main

if __name__ == "__main__":
    sys.exit(main())
