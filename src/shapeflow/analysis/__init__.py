"""Stage 5, analysis of runs: observables, the summary, attractors, reconstruction in space."""
