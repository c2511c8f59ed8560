"""sympy printers for the generated code: only what pays is overridden."""

from __future__ import annotations

from sympy.printing.c import C99CodePrinter
from sympy.printing.pycode import PythonCodePrinter


class CPrinter(C99CodePrinter):
    """Small integer powers as products (no pow()), 1/x as a divide; rationals as
    double quotients, which the compiler folds."""

    def _print_Pow(self, expr):
        base, e = expr.as_base_exp()
        if e.is_Integer and 2 <= e <= 4:
            b = self.parenthesize(base, 100)
            return "(" + "*".join([b] * int(e)) + ")"
        if e.is_Integer and e == -1:
            return f"(1.0/{self.parenthesize(base, 100)})"
        return super()._print_Pow(expr)

    def _print_Rational(self, expr):
        return f"({int(expr.p)}.0/{int(expr.q)}.0)"

    def _print_Integer(self, expr):
        return f"{int(expr.p)}.0" if abs(expr.p) > 1 else str(expr.p)


class CasadiPrinter(PythonCodePrinter):
    """Plain Python arithmetic on SX scalars; integer powers as products."""

    def _print_Pow(self, expr, rational=False):
        base, e = expr.as_base_exp()
        if e.is_Integer and 2 <= e <= 4:
            b = self.parenthesize(base, 100)
            return "(" + "*".join([b] * int(e)) + ")"
        return super()._print_Pow(expr, rational=rational)

    def _print_Rational(self, expr):
        return f"({int(expr.p)}/{int(expr.q)})"


def c_code(expr) -> str:
    return CPrinter().doprint(expr)


def casadi_code(expr) -> str:
    return CasadiPrinter().doprint(expr)
