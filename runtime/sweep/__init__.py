"""Monte Carlo campaigns: the spec, draws, executors, the journal and the summary."""
