"""Trajectory optimization on the generated model (issue 24; docs/planning.md).

options.py    a plan's options ([plan] table, API, CLI) and their one validation
ocp.py        the OCP and its direct multiple-shooting transcription (reusable by a receding horizon)
kernels.py    one interval's step and its derivatives, compiled once per model into the cache
assembly.py   IPOPT's constraint Jacobian and Lagrangian Hessian assembled from those kernels
plan.py       runtime.plan(mission): the problem of a mission, solved and checked
output.py     a plan's files (plan.npz, plan.json, figures) written as one unit; reading them back
figures.py    a plan's figures (end-effector path, rotor speeds, joints)
reference.py  [reference] kind = "planned": a plan as a mission's reference rows
"""
