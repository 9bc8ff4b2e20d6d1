"""Learning on robolab's environments: tabular learners, dynamic programming, bandits, and
stable-baselines3, with run directories that every robolab command reads."""

import robolab  # noqa: F401  (chooses MuJoCo's GL backend before anything imports mujoco)
