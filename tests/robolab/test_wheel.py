"""A wheel built from the repository, installed in a fresh venv outside the checkout: one
import package (robolab, with robolab.training and robolab.estimation inside it), the
models found, the command working."""

from __future__ import annotations

import json
import os
import subprocess
import sys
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
    # (the folders the dependencies were imported from here: a venv's site-packages, or
    # any folder a development setup put on the path)
    import gymnasium
    import mujoco
    import numpy
    import stable_baselines3

    deps = sorted(
        {str(Path(m.__file__).parent.parent) for m in (gymnasium, mujoco, numpy, stable_baselines3)}
    )
    (target_site / "zz_test_deps.pth").write_text("\n".join(deps) + "\n")

    script = textwrap.dedent(
        """
        import json, gymnasium, robolab, robolab.assets
        env = gymnasium.make("robolab/CartPole-v0")
        obs, _ = env.reset(seed=0)
        env.step(0)
        cleaner = gymnasium.make("robolab/Cleaner-v0", layout="seed-room-b")  # room.xml + cleaner.xml
        cleaner.reset(seed=0)
        cleaner.step(cleaner.action_space.sample())
        import robolab.training.runs, robolab.estimation.filters
        import importlib.util
        print(json.dumps({"robolab": robolab.__file__,
                          "models": str(robolab.assets.models_dir()),
                          "training": robolab.training.runs.__file__,
                          "top": [n for n in ("training", "estimation")
                                  if importlib.util.find_spec(n) is not None]}))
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
    # one import package: a user's own training.py or estimation/ is theirs
    assert Path(found["training"]) == target_site / "robolab" / "training" / "runs.py"
    assert found["top"] == []
    installed = sorted(
        p.name for p in target_site.iterdir() if not p.name.endswith((".pth", ".dist-info"))
    )
    assert installed == ["robolab"], installed
    (tmp_path / "training.py").write_text("raise SystemExit('the user training.py was imported')\n")
    (tmp_path / "estimation").mkdir()
    (tmp_path / "estimation" / "__init__.py").write_text(
        "raise SystemExit('estimation/ imported')\n"
    )
    listed = subprocess.run(
        [str(venv / "bin" / "robolab"), "envs", "--json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        check=True,
    )
    ids = [row["id"] for row in json.loads(listed.stdout)["envs"]]
    assert "robolab/CartPole-v0" in ids and "robolab/CleanerTiles-v0" in ids
    evaluated = subprocess.run(
        [
            str(python),
            "-m",
            "robolab.cli",
            "evaluate",
            "lqr",
            "--env",
            "robolab/CartPole-v0",
            "--episodes",
            "1",
            "--json",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        check=True,
    )
    assert json.loads(evaluated.stdout)["mean_return"] == 500.0
    # the README's command-line quick start, from a directory outside the checkout (small
    # budgets): shipped policies by name, the version
    version = subprocess.run(
        [str(venv / "bin" / "robolab"), "--version"], capture_output=True, text=True, env=env
    )
    assert version.stdout.strip() == f"robolab {_pyproject_version()}"
    made: dict[str, str] = {}
    for argv in quick_start():
        argv = [made.get(a, a) for a in argv]
        done = subprocess.run(
            [str(venv / "bin" / "robolab"), *argv, "--json"],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            env=env,
        )
        assert done.returncode == 0, (argv, done.stderr[-2000:])
        out = json.loads(done.stdout)
        if argv[0] == "train":
            made["runs/CartPole-v0__q-learning__0__<time>"] = out["run"]
        if argv[0] == "evaluate" and argv[1] == "pretrained:cleaner":
            assert out["task"] == "cleaning" and out["policy_file"].startswith(str(target_site))


# The README's quick start with budgets a test can afford.
SMALL = {"--episodes": "2", "--runs": "2", "--steps": "40"}
MORE = {"train": ["--episodes", "30"], "render": ["--max-steps", "3"]}


def quick_start() -> list[list[str]]:
    """The ``robolab`` lines of the README's command-line quick start, budgets made small."""
    import shlex

    text = (REPO / "README.md").read_text()
    section = text[text.index("## Quick start: the command line") :]
    block = section[
        section.index("```shell") + 8 : section.index("```", section.index("```shell") + 8)
    ]
    lines = []
    for line in block.splitlines():
        if not line.startswith("robolab "):
            continue
        words = shlex.split(line)[1:]
        words = [SMALL.get(words[i - 1], w) if i else w for i, w in enumerate(words)]
        lines.append(words + [w for w in MORE.get(words[0], []) if w not in words])
    assert {w[0] for w in lines} >= {"train", "evaluate", "render", "estimate"}
    return lines


def _pyproject_version() -> str:
    import tomllib

    return tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
