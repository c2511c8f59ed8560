"""Monte Carlo campaigns (``qrm sweep``, docs/robustness.md), one module per concept:

spec       the sweep spec file: parsed and validated into a Spec, its runs checked, its tasks
draws      what is random about one run: initial state, mismatched plant, disturbances, noise
one_run    one (scenario, run, controller): its simulation and its metrics row, crash, success
executors  running the tasks: serial, processes, threads or Dask, batched, bounded submission
cluster    a running Dask cluster: its address, the connection, the inputs carried to its workers
rows       a runs.csv row: its columns, its line with row_sha256, verified and parsed back
journal    DIR/runs.csv as the runs finish, and --resume (verified rows kept, the others rerun)
summary    per (scenario, controller): success rate, crashes, percentiles, the Markdown table
output     DIR's files written as one unit (runs.csv, summary, figures); DIR checked writable
campaign   one campaign end to end (main_sweep, the CLI's work) and SweepInterrupted
"""
