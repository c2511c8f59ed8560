"""The input files (model files, and the validation helpers that missions and sweep
specs share), read and validated once; derive/ and runtime/ both import this package,
and it imports neither.  Stdlib and numpy only."""
