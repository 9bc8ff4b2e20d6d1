"""Learning on robolab's environments: tabular learners and stable-baselines3 (later issues)."""
