"""The bottom layer, imported by derive/, runtime/ and the command, importing none of them
(stdlib and numpy only):

model_file   a model file read and validated (Model; the chain's parameters)
validation   the checks that model files, missions and sweep specs share (one line each)
exact        floats as exact rationals (axes, lengths) for the derivation
files        the one writer (atomic files, sets of files swapped whole) and the one reader
             of files named by data
outputs      a run's files written together as a unit, with a manifest, under a lock
cache        the cache directory: where it is, when it is trusted, one entry built once
resources    where the shipped data lives (models/, missions/, generated/, ...)
terminal     progress bars on a terminal, and a quiet exit when stdout goes away
"""
