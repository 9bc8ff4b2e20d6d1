import os
import signal

import numpy as np
import pytest

from .evaluated_runs import LEVELS, write_run


@pytest.fixture
def ctrl_c_after_first_checkpoint(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """A deep run gets SIGINT (Ctrl-C) right after its first periodic checkpoint; the list
    fills with the timesteps of every checkpoint saved. ``monkeypatch.undo()`` ends it."""
    import robolab.training.deep.run as deep

    real, saved = deep.save_checkpoint, []

    def save_then_ctrl_c(run, model, venv, keep, *args, **kwargs):
        path = real(run, model, venv, keep, *args, **kwargs)
        if not saved:
            os.kill(os.getpid(), signal.SIGINT)
        saved.append(int(model.num_timesteps))
        return path

    monkeypatch.setattr(deep, "save_checkpoint", save_then_ctrl_c)
    return saved


@pytest.fixture
def sweep(tmp_path):
    """3 algorithms x 10 seeds; final returns drawn around each algorithm's level."""
    rng = np.random.default_rng(0)
    finals = {}
    for g, (algo, level) in enumerate(LEVELS.items()):
        finals[algo] = []
        for seed in range(10):
            curve = [min(500.0, level * k / 8 + rng.normal(0, 40)) for k in range(1, 9)]
            write_run(tmp_path, algo, seed, curve, alpha=0.1 * (g + 1))
            finals[algo].append(curve[-1])
    return tmp_path, finals
