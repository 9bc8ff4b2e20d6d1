"""Tabular learners: the Q-learning family, Monte Carlo control and Dyna planning, the
discretisation and exploration they use, and their training loop.

Importing the package imports every agent module, so that
:meth:`~robolab.training.tabular.agents.TabularAgent.load` rebuilds a saved agent of any kind
(a planning agent registers itself in
:data:`~robolab.training.tabular.agents.PLANNING_AGENTS`).
"""

from robolab.training.tabular import agents, dyna  # noqa: F401
