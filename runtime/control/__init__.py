"""The controller: the paper's laws, the observer, gains, the mixer and the references (§III, §IV)."""
