"""A video of an estimator at work: the true cart-pole and, as a translucent ghost, what the
estimator believes, with LQR balancing on the estimate (``make demo``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from robolab.controllers import LQRController
from robolab.estimation.estimator import Estimator
from robolab.estimation.filters import make_estimator
from robolab.estimation.models import DEFAULT_SIGMA_FORCE, CartPoleModels
from robolab.render import VideoWriter, overlay_text
from robolab.sensors import SensorModel

__all__ = [
    "record_estimate_video",
]


def record_estimate_video(
    path: str | Path,
    estimator: str | Estimator = "kf",
    *,
    steps: int = 300,
    seed: int = 0,
    noise_scale: float = 1.0,
    sigma_force: float = DEFAULT_SIGMA_FORCE,
    width: int = 640,
    height: int = 480,
) -> dict[str, Any]:
    """Balance the pole with LQR acting on ``estimator``'s estimate of the encoders' readings
    (a :data:`~robolab.estimation.filters.ESTIMATORS` name, or any cart-pole
    :class:`~robolab.estimation.estimator.Estimator` measuring the two encoders),
    pushed by a random force, and stream the frames (truth plus the estimate's ghost) to
    ``path``. Returns the position and angle RMSE of the run and whether it stayed up."""
    env = gym.make(
        "robolab/CartPoleContinuous-v0",
        render_mode="rgb_array",
        width=width,
        height=height,
        camera="track",
    )
    raw = env.unwrapped
    models = CartPoleModels(env)
    sensors = SensorModel(raw.model, names=models.measured, noise_scale=noise_scale, seed=seed)
    if isinstance(estimator, Estimator):
        est, label = estimator, estimator.name
    else:
        est, label = make_estimator(estimator, models, sensors, sigma_force=sigma_force), estimator
    lqr = LQRController(env)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    est.reset(*models.initial_belief())
    est.update(sensors.read(raw.data))
    errors, up = [], True
    with VideoWriter(path, env.metadata["render_fps"]) as video:
        for t in range(steps):
            u = lqr.control(est.x)
            models.apply_force(raw.data, float(rng.normal(0.0, sigma_force)))
            _, _, terminated, truncated, info = env.step(np.array([u], dtype=np.float32))
            x, _ = est.step(u, sensors.read(raw.data))
            errors.append(x - info["state"])
            raw.show_estimate(x)
            frame = overlay_text(
                env.render(),
                [
                    f"{label.upper()} estimate (pink) and truth; LQR on the estimate",
                    f"encoder noise x{noise_scale:g}  step {t + 1}  angle error "
                    f"{np.degrees(x[1] - info['state'][1]):+.2f} deg",
                ],
            )
            video.write(frame)
            if terminated or truncated:
                up = False
                break
    env.close()
    e = np.array(errors)
    return {
        "path": str(path),
        "frames": video.frames,
        "balanced": up,
        "rmse": np.sqrt((e**2).mean(axis=0)).tolist(),
    }
