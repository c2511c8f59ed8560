"""The CasADi backend: generated Python building SX Functions (no sympy at import)."""

from __future__ import annotations

from .printing import casadi_code

NAME = "casadi"
PRINTER = casadi_code
TEMPLATES = {"casadi/qrm_casadi.py.jinja": "casadi/qrm_casadi.py"}
COMMENT = ("#", "# ", "#")
