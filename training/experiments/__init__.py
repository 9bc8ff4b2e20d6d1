"""Experiments over many runs: sweeps (a local pool or a Ray cluster), estimator sweeps,
statistics across seeds (``robolab compare``, with rliable), their plots, and the HTML report."""
