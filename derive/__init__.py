"""Symbolic derivation of the aerial manipulator (pure SymPy; nothing numeric).

models/*.toml -> model_file -> kinematics -> lagrangian -> decomposition (pipeline.derive,
the reference) -> lemmas; beside it the structured forms (codegen/structured.py, built
from the same kinematics) -> kernels -> verify (against the reference) -> generate,
which renders templates/ into generated/ (README's data-flow diagram).
"""
