#!/usr/bin/env bash
# The NMPC's Crocoddyl anchor venv (docs/nmpc-anchor.md), apart from .venv: the project's
# Pinocchio anchor keeps pin 4.1.0 there, and crocoddyl 3.2.1's wheel is built against
# libpinocchio 4.0.0 while it asks only for "libpinocchio" (unpinned).  Pinocchio is a
# header-template library: crocoddyl inlines pinocchio::Model's layout, and 4.1.0 added four
# vectors (acceleration and jerk limits) before Model::gravity, so with 4.1.0 crocoddyl reads
# gravity (and everything after it) at the wrong offset: accelerations off by 9.81, garbage,
# segfaults.  Hence the exact pins below (boost 1.90 and urdfdom 6 agree with 4.0.0 too).
# Idempotent: an existing venv with these versions is kept.  Prints the venv's python.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CROCODDYL_VENV:-$ROOT/build/crocoddyl-venv}"
# The whole resolved set (pip freeze of a working venv), so a later release of any of them
# cannot change what is measured.
PINS=(
    "crocoddyl==3.2.1" "libcrocoddyl==3.2.1"
    "pin==4.0.0" "libpinocchio==4.0.0"
    "mim-solvers==0.3.0" "libmim-solvers==0.3.0" "proxsuite==0.8.0"
    "eigenpy==3.13.0" "coal==3.0.3" "libcoal==3.0.3" "numpy==2.4.6" "scipy==1.17.1"
    "example-robot-data==5.0.0" "example-robot-data-loaders==5.0.0" "jrl-cmakemodules==2.1.0"
    "cmeel==0.62.0" "cmeel-boost==1.90.0" "cmeel-urdfdom==6.0.0" "cmeel-assimp==6.0.5"
    "cmeel-console-bridge==1.0.2.3" "cmeel-octomap==1.10.0" "cmeel-qhull==8.0.2.1"
    "cmeel-tinyxml2==11.0.0" "cmeel-zlib==1.3.2"
)
want="crocoddyl=3.2.1 pinocchio=4.0.0 mim_solvers=0.3.0"
have() {
    "$VENV/bin/python" - <<'EOF' 2>/dev/null
import crocoddyl, pinocchio, mim_solvers
from importlib.metadata import version
print(f"crocoddyl={crocoddyl.__version__} pinocchio={pinocchio.__version__} mim_solvers={version('mim-solvers')}")
EOF
}
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
if [ "$(have || true)" != "$want" ]; then
    "$VENV/bin/python" -m pip install -q "${PINS[@]}"
fi
got="$(have)"
[ "$got" = "$want" ] || { echo "crocoddyl_env: $VENV has '$got', want '$want'" >&2; exit 1; }
echo "$VENV/bin/python  ($got)"
