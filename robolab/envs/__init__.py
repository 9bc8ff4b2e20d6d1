"""robolab's environments, one module each, on the shared :mod:`robolab.envs.base`."""
