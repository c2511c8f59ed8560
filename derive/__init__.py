"""Symbolic derivation of the aerial manipulator (pure SymPy; nothing numeric).

models/*.toml -> model_file -> kinematics -> lagrangian -> decomposition -> lemmas,
and codegen renders templates/ into generated/.
"""
