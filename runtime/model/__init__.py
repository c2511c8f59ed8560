"""The model object: a generated set resolved, loaded and checked; its compiled functions and parameters."""
