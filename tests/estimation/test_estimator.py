"""The one Estimator interface: the cart-pole's filters and the cleaner's localisers."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import robolab  # noqa: F401  (registers the env ids)
from robolab.estimation.compare import Recorder
from robolab.estimation.estimator import EstimateError, Estimator
from robolab.estimation.filters import make_estimator
from robolab.estimation.localization import make_localizer
from robolab.estimation.models import ENCODERS, CartPoleModels
from robolab.sensors import SensorModel

PACKAGE = Path(__file__).resolve().parents[2] / "estimation"


@pytest.fixture(scope="module")
def both() -> dict:
    cart = gym.make("robolab/CartPoleContinuous-v0")
    models = CartPoleModels(cart)
    kf = make_estimator("kf", models, SensorModel(models.model, names=ENCODERS))
    cleaner = gym.make("robolab/Cleaner-v0", layout="seed-room-a", sensor_noise=0.0)
    cleaner.reset(seed=0)
    ekf = make_localizer("ekf", cleaner)
    x0 = np.array([0.75, 0.75, math.pi / 2])
    return {
        "kf": (kf, *models.initial_belief(), 0.0, np.zeros(2)),
        "ekf": (ekf, x0, np.eye(3) * 1e-4, np.zeros(3), ekf.range_model.ranges(x0)),
    }


@pytest.mark.parametrize("name", ["kf", "ekf"])
def test_either_estimator_is_driven_the_same_way(both, name) -> None:
    est, x0, P0, u, z = both[name]
    assert isinstance(est, Estimator) and est.n == len(x0) == len(est.state_names)
    # The comparison's recorder (the observer of a closed loop) drives either one.
    rec = Recorder(est, runs=1, steps=3)
    rec.reset(x0, P0)
    rec.update(z)
    for _ in range(3):
        rec.predict(u)
        rec.update(z)
    rec.finish()
    assert not rec.diverged.any() and np.all(np.isfinite(rec.x_hat))
    np.testing.assert_allclose(rec.x_hat[0, -1], est.x)
    assert est.steps == 3 and est.updates == 4 and est.rejected == 0
    # the NIS is over the readings used (the localisers leave out rays near corners)
    assert est.nis is not None and 0 < est.nis_dof <= len(z) and rec.nis_dof[0, -1] == est.nis_dof
    # predict then update is step
    x_split = est.x
    est.reset(x0, P0)
    x, P = est.step(u, z)
    assert np.all(np.isfinite(x)) and np.all(np.linalg.eigvalsh(P) > 0)
    assert x_split.shape == x.shape


@pytest.mark.parametrize("name", ["kf", "ekf"])
def test_either_estimator_refuses_the_same_way(both, name) -> None:
    est, x0, P0, u, z = both[name]
    fresh = type(est)(est.models, est.R, est.Q) if name == "kf" else type(est)(est.range_model)
    with pytest.raises(RuntimeError, match="before reset"):
        fresh.predict(u)
    with pytest.raises(ValueError, match="x0 must have shape"):
        est.reset(x0[:-1], P0)
    with pytest.raises(ValueError, match="P0 must be symmetric"):
        est.reset(x0, P0 + np.triu(np.ones_like(P0), 1) * 1e-3)
    est.reset(x0, P0)
    with pytest.raises(ValueError, match="z must"):
        est.step(u, np.zeros(len(z) + 1))
    assert est.steps == 0  # a bad z is refused before the prediction


def test_a_non_finite_estimate_is_an_estimate_error(both) -> None:
    assert issubclass(EstimateError, FloatingPointError) and issubclass(EstimateError, ValueError)
    ekf, x0, P0, _, _ = both["ekf"]
    ekf.reset(x0, P0)
    with pytest.raises(EstimateError):
        ekf.predict({"d_left": 1e308, "d_right": 1e308, "gyro_z": 0.0})


def test_no_module_reads_another_objects_private_attributes() -> None:
    """``other._name`` only on ``self`` and ``cls``: envs and other modules' objects are read
    through their public accessors."""
    found = []
    for path in sorted(PACKAGE.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))
                and not (isinstance(node.value, ast.Call) and ast.unparse(node.value) == "super()")
            ):
                found.append(f"{path.name}:{node.lineno} .{node.attr}")
    assert not found, found


def test_the_video_takes_an_estimator_or_a_name(tmp_path) -> None:
    from robolab.estimation.video import record_estimate_video

    models = CartPoleModels(gym.make("robolab/CartPoleContinuous-v0"))
    ukf = make_estimator("ukf", models, SensorModel(models.model, names=ENCODERS))
    given = record_estimate_video(tmp_path / "ukf.mp4", ukf, steps=10, width=64, height=48)
    named = record_estimate_video(tmp_path / "kf.mp4", "kf", steps=10, width=64, height=48)
    for out in (given, named):
        assert out["frames"] == 10 and out["balanced"] and out["rmse"][1] < 0.01
    assert ukf.steps == 10  # the video drove the estimator it was given
