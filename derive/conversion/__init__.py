"""A robot description (URDF or MJCF) -> model file, through one kinematic tree.

The readers (derive/urdf.py, derive/mjcf.py) turn a file into a ``Tree`` of links
(each with its inertial) and joints (type, parent, child, the child frame's pose at
zero, axis, limits, mimic; tree.py).  Everything else is written once, in this package,
on the tree (transforms.py: compose, snap, lock; convert.py: the model's tables;
render.py: the model file's text; command.py: the options, ``model_text`` and the
command ``qrm derive from-urdf|from-mjcf``):

* ``compose``: a vehicle and an arm from two descriptions (``--base``/``--base-mass``,
  ``--mount``): the arm's root hangs from the vehicle's root by a fixed joint.
* ``snap_rotations``: a fixed rotation within ``tol`` rad of one of the 24 rotations
  that permute the axes (a multiple of pi/2 about each axis) becomes that rotation
  exactly.  At the default tolerance (SNAP_NOISE) only what the doubles of exact
  multiples of pi/2 leave (cos(pi/2) = 6e-17) is cleaned; an author's rounding
  (1.5708, 1.570796325) is snapped only when asked (``--snap-angles TOL``), and every
  snap is reported.
* ``lock``: a movable joint becomes a fixed joint at a value (``--lock JOINT=VALUE``);
  by default every movable joint off the path from the root to the end effector
  (gripper fingers, a mimic joint, a second arm) is locked at 0 (clipped into its
  limits; a mimic joint at its relation), and reported.
* ``convert``: the tree as the model file's tables:
  the root link and every link fixed to it are the quadrotor (its frame: the root
  link frame moved to their CoM); the revolute joints on the path to the end
  effector are the arm; fixed rotations are pushed down the chain with
  Rot(S) Rot(a, t) = Rot(S a, t) Rot(S), because the format has no fixed rotations.

Errors are ``UrdfError`` (the module's one error type, a ``ValueError``; its name is
historical): one line naming the file and the element.
"""
