"""State estimation on robolab's environments: sensors in, beliefs out.

``bayes`` (MMSE, MMAE and MAP of a scalar; linear MMSE), ``identify`` (least squares,
ridge and LASSO models of the cart-pole), ``models`` (the cart-pole's linear and MuJoCo
process models), ``filters`` (finite differences, Kalman, steady-state Kalman, EKF, UKF,
sliding-window linear MMSE behind one interface), ``video`` (an estimate drawn beside the
truth).
"""

import robolab  # noqa: F401  (chooses MuJoCo's GL backend before anything imports mujoco)
