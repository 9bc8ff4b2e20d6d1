"""Deep RL with stable-baselines3: runs from RL Zoo style configs, features extractors for
robolab's Dict observations, the team vec env, and policies in a format that runs no code."""
