"""A short waypoint mission of the paper's arm (3 s, two waypoints, 60 intervals of 50 ms):
the planner's tests (test_plan, test_nmpc) and bench/plan_bench.py's solver comparison; and a
mission tracking the plan in DIR/planned (TRACK.format(model=, joints=))."""

SHORT = """
name = "short"
duration = 3.0
model = "paper"
[initial]
com = [0.0, 0.0, 1.0]
attitude = [0.0, 0.0, 0.2]
joints = [0.0, 0.5]
[disturbance]
locked = [0.0, 0.0, 0.0]
[reference]
kind = "waypoints"
end_effector = [[0.5, 0.0, 1.0], [0.5, 0.5, 1.2]]
times = [1.5, 3.0]
yaw = [0.0]
theta1 = [0.0]
theta2 = [0.0]
[plan]
step = 0.05
"""

TRACK = """
name = "track"
duration = 10.0
model = "{model}"
[initial]
com = [0.0, 0.0, 1.0]
attitude = [0.0, 0.0, 0.0]
joints = {joints}
[disturbance]
locked = [0.0, 0.0, 0.0]
[reference]
kind = "planned"
plan = "planned"
[integrator]
method = "etd4"
dt = 0.002
"""
