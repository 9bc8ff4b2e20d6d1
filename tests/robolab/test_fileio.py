import errno
import subprocess
import sys

import pytest

from robolab.checks import check_number, check_rewards
from robolab.fileio import (
    DirectoryLock,
    DirectoryLockedError,
    DiskFullError,
    atomic_path,
    atomic_write_text,
)


def test_atomic_write_replaces_whole_file(tmp_path):
    target = tmp_path / "config.yaml"
    atomic_write_text(target, "a: 1\n")
    atomic_write_text(target, "a: 2\n")
    assert target.read_text() == "a: 2\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.yaml"]


def test_failed_write_keeps_old_file_and_leaves_no_part(tmp_path):
    target = tmp_path / "q_table.npz"
    target.write_bytes(b"old")
    with pytest.raises(KeyError), atomic_path(target) as tmp:
        assert tmp.suffix == ".npz" and tmp.parent == tmp_path
        tmp.write_bytes(b"half")
        raise KeyError("writer died")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["q_table.npz"]


def test_full_disk_names_the_directory(tmp_path):
    target = tmp_path / "model.zip"
    with (
        pytest.raises(DiskFullError, match=f"no space left on {tmp_path}"),
        atomic_path(target) as tmp,
    ):
        tmp.write_bytes(b"x")
        raise OSError(errno.ENOSPC, "No space left on device")
    assert list(tmp_path.iterdir()) == []


def test_lock_refuses_a_second_process_and_is_freed(tmp_path):
    code = (
        "import sys\nfrom robolab.fileio import DirectoryLock, DirectoryLockedError\n"
        "try:\n    DirectoryLock(sys.argv[1], 'run').acquire()\n"
        "except DirectoryLockedError as e:\n    print(e); sys.exit(3)\n"
    )
    with DirectoryLock(tmp_path, "run"):
        out = subprocess.run(
            [sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True
        )
        assert out.returncode == 3
        assert "in use by another robolab process" in out.stdout
        with pytest.raises(DirectoryLockedError):
            DirectoryLock(tmp_path).acquire()  # another descriptor, same process
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True)
    assert out.returncode == 0


@pytest.mark.parametrize(
    ("value", "kwargs", "message"),
    [
        (1.5, {"low": 0, "high": 1, "low_open": True}, r"gamma must be a number in \(0, 1\]"),
        (float("nan"), {"low": 0, "high": 1}, "got nan"),
        (True, {}, "a finite number"),
        (1 + 2j, {}, "a finite number"),
        ("0.5", {}, "a finite number"),
        (2.0, {"low": 1, "integer": True}, "an integer >= 1"),
        (0, {"low": 0, "low_open": True}, "> 0"),
    ],
)
def test_check_number_refuses(value, kwargs, message):
    with pytest.raises(ValueError, match=message):
        check_number("gamma", value, **kwargs)


def test_check_rewards_overrides_the_defaults_and_names_what_is_wrong():
    defaults = {"clean": 1.0, "time": -0.01}
    assert check_rewards(None, defaults) == defaults
    assert check_rewards({"time": -1}, defaults) == {"clean": 1.0, "time": -1.0}
    with pytest.raises(ValueError, match="rewards must be a dict of reward weights, got"):
        check_rewards([1.0], defaults)
    with pytest.raises(
        ValueError, match=r"unknown reward weight 'tme' \(did you mean 'time'\?\); the weights are"
    ):
        check_rewards({"tme": 1.0}, defaults)
    with pytest.raises(ValueError, match=r"rewards\['clean'\] must be a finite number, got True"):
        check_rewards({"clean": True}, defaults)


def test_check_number_accepts_numpy_scalars():
    import numpy as np

    assert check_number("n", np.int64(3), 1, integer=True) == 3
    assert check_number("gamma", np.float32(0.5), 0, 1) == 0.5
    assert check_number("gamma", 1, 0, 1, low_open=True) == 1.0


def test_check_output_takes_what_a_writer_can_make(tmp_path):
    from robolab.fileio import check_output

    video = tmp_path / "new" / "deeper" / "video.mp4"
    assert check_output(video) == video
    assert check_output(tmp_path / "new" / "dir", "directory") == tmp_path / "new/dir"
    (tmp_path / "old.mp4").write_bytes(b"x")
    check_output(tmp_path / "old.mp4", suffixes=(".mp4",))  # replaced atomically
    check_output(tmp_path, "directory")  # an existing directory
    with pytest.raises(ValueError, match="kind must be one of"):
        check_output(tmp_path, "folder")
