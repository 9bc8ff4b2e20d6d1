"""A wheel built from the repository, installed in a fresh venv, finds the models."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_wheel_in_a_fresh_venv_finds_the_models(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(dist),
            str(REPO),
        ],
        check=True,
    )
    (wheel,) = dist.glob("robolab-*.whl")

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(python),
            "install",
            "--no-deps",
            "-q",
            str(wheel),
        ],
        check=True,
    )
    # Dependencies (mujoco, gymnasium, ...) come from this venv's site-packages as a plain
    # path entry; its .pth files, among them the editable install of robolab, are not read.
    target_site = Path(
        subprocess.run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    deps = sysconfig.get_paths()["purelib"]
    (target_site / "zz_test_deps.pth").write_text(deps + "\n")

    script = textwrap.dedent(
        """
        import json, gymnasium, robolab, robolab.assets
        env = gymnasium.make("robolab/CartPole-v0")
        obs, _ = env.reset(seed=0)
        env.step(0)
        cleaner = gymnasium.make("robolab/Cleaner-v0", layout="seed-room-b")  # room.xml + cleaner.xml
        cleaner.reset(seed=0)
        cleaner.step(cleaner.action_space.sample())
        print(json.dumps({"robolab": robolab.__file__,
                          "models": str(robolab.assets.models_dir())}))
        """
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    result = subprocess.run(
        [str(python), "-c", script],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        check=True,
    )
    found = json.loads(result.stdout.strip().splitlines()[-1])
    assert Path(found["robolab"]).is_relative_to(target_site)
    assert Path(found["models"]) == target_site / "robolab" / "models"
    assert (Path(found["models"]) / "cartpole.xml").is_file()
