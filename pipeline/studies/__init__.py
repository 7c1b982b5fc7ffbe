"""Studies the pipeline runs over many independent tasks (formulation sweep, sensitivity grid,
feasible-set sampling, robustness Monte Carlo, N-area scaling), all through ``runner``."""
