"""One closed-loop run: missions, the compiled loop, the run, its Result and metrics."""
