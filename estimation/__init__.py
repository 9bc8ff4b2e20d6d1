"""State estimation on robolab's environments: Kalman filters, LMMSE, Bayesian (later issues)."""
