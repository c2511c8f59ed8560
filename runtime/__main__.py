"""python -m qrm_toolchain.runtime: an alias of the runtime commands of ``qrm`` (runtime/commands/)."""

import sys

from qrm_toolchain.runtime.commands import main

if __name__ == "__main__":
    sys.exit(main())
