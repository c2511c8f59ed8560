"""python -m qrm_toolchain.runtime.commands: the same as ``python -m qrm_toolchain.runtime``."""

import sys

from . import main

if __name__ == "__main__":
    sys.exit(main())
