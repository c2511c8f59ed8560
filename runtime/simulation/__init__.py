"""One closed-loop run, one concept per module (simulate's path, in the order it runs):

mission       a mission file (missions/*.toml) parsed and checked into a Mission
overrides     simulate's keywords as one RunOptions, applied to the mission (prepare)
checks        the one check of what a run is asked to do (check_run) and its field names
limits        what the machine can hold: a run's memory and step limits
signals       the grid's reference rows, their Algorithm-1 rows, disturbance and noise rows
state         the closed loop's state: its components' names and its initial value
integrators   rk4 and etd4 (exponential RK4 for the stiff shape rates) as CasADi steps
loop          the closed loop as one CasADi graph, and the layout of its rows
driver        that graph generated to C, compiled and run (build, ClosedLoop, LoopInputs)
batch_c       the C of the batched loop: the step emitted lane-wise (GCC vectors), its time loop
batch         LANES runs of a compiled loop in lock step (BatchLoop, Lane; masked lanes)
batch_run     many runs prepared as simulate prepares them, advanced by the batch (a sweep's path)
run           simulate(): mission -> prepared run -> compiled loop -> Result
result        Result: a logged run's arrays, metrics and parameters (save, plot, to_dataframe)
metrics       the metrics of a logged run (docs/reproduction.md, "Metrics")
linearization runtime.hover and runtime.linearize of a model or mission; a mission's LQR trim point
"""
