"""The C99 backend: printer and template -> file pairs (SymForce-style config)."""

from __future__ import annotations

from .printing import c_code

NAME = "c99"
PRINTER = c_code
TEMPLATES = {
    "c99/qrm_model.h.jinja": "c/qrm_model.h",
    "c99/qrm_model.c.jinja": "c/qrm_model.c",
    "c99/qrm_pyext.c.jinja": "c/qrm_pyext.c",
    "c99/qrm_closed_loop.c.jinja": "c/qrm_closed_loop.c",
    "c99/qrm_controller.h.jinja": "c/qrm_controller.h",
    "c99/qrm_controller.c.jinja": "c/qrm_controller.c",
}
COMMENT = ("/*", " * ", " */")
