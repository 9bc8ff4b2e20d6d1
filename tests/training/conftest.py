import os
import signal

import pytest


@pytest.fixture
def ctrl_c_after_first_checkpoint(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """A deep run gets SIGINT (Ctrl-C) right after its first periodic checkpoint; the list
    fills with the timesteps of every checkpoint saved. ``monkeypatch.undo()`` ends it."""
    import training.deep as deep

    real, saved = deep.save_checkpoint, []

    def save_then_ctrl_c(run, model, venv, keep):
        path = real(run, model, venv, keep)
        if not saved:
            os.kill(os.getpid(), signal.SIGINT)
        saved.append(int(model.num_timesteps))
        return path

    monkeypatch.setattr(deep, "save_checkpoint", save_then_ctrl_c)
    return saved
