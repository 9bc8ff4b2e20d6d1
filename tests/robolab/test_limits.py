"""Every count and size a user can type has an upper bound, checked before any work, and the
message gives the bound: env arguments, layouts, seeds and the CLI's counts."""

from __future__ import annotations

import gymnasium as gym
import pytest

import robolab  # noqa: F401  (registers the envs)
from robolab.checks import MAX_EPISODE_STEPS, MAX_SEED, check_count, check_number, check_seed
from robolab.cli import main
from robolab.envs.base import MAX_FRAME_SKIP
from robolab.layouts import MAX_LAYOUT_SIDE, LayoutError, parse
from robolab.team import make_team

FRAME_SKIP_IDS = [
    "robolab/CartPole-v0",
    "robolab/CartPoleContinuous-v0",
    "robolab/CartPoleSwingup-v0",
    "robolab/Cleaner-v0",
    "robolab/CleanerMaps-v0",
    "robolab/CleanerTiles-v0",
    "robolab/CleanerDiscrete-v0",
]
TEAM_IDS = ["robolab/TeamGrid-v0", "robolab/TeamCleaner-v0", "robolab/TeamCleanerTiles-v0"]


@pytest.mark.parametrize("env_id", FRAME_SKIP_IDS)
def test_frame_skip_past_its_bound_is_refused_when_the_env_is_made(env_id):
    # frame_skip=10**9 was taken, and the first step() ran a billion physics steps
    for value in (MAX_FRAME_SKIP + 1, 10**9):
        with pytest.raises(ValueError, match=rf"frame_skip must be at most {MAX_FRAME_SKIP} "):
            gym.make(env_id, frame_skip=value)
    env = gym.make(env_id, frame_skip=MAX_FRAME_SKIP)  # the bound itself is a valid setting
    env.close()


@pytest.mark.parametrize("env_id", ["robolab/TeamCleaner-v0", "robolab/TeamCleanerTiles-v0"])
def test_a_team_of_mujoco_cleaners_bounds_frame_skip_too(env_id):
    with pytest.raises(ValueError, match=rf"frame_skip must be at most {MAX_FRAME_SKIP} "):
        make_team(env_id, frame_skip=10**9)


@pytest.mark.parametrize("env_id", TEAM_IDS)
def test_a_team_episode_has_a_bounded_length(env_id):
    with pytest.raises(
        ValueError, match=rf"max_steps must be an integer in \[1, {MAX_EPISODE_STEPS}\]"
    ):
        make_team(env_id, max_steps=MAX_EPISODE_STEPS + 1)


@pytest.mark.parametrize(
    ("name", "value", "bound"),
    [("map_size", 10**6, 256), ("map_scales", 1000, 8), ("map_factor", 10**3, 8)],
)
def test_map_observation_sizes_are_bounded(name, value, bound):
    # a 10**6-pixel map side asked for 3 x 4 x 10**12 bytes of observation
    with pytest.raises(ValueError, match=rf"must be at most {bound} \(map "):
        gym.make("robolab/CleanerMaps-v0", **{name: value})


def test_a_layout_larger_than_the_bound_is_refused_before_it_is_read():
    wide = "#" * (MAX_LAYOUT_SIDE + 1)
    rows = [wide, "#E" + "." * (MAX_LAYOUT_SIDE - 2) + "#", wide]
    with pytest.raises(LayoutError, match=f"at most {MAX_LAYOUT_SIDE} x {MAX_LAYOUT_SIDE}"):
        parse("\n".join(rows), "wide")
    tall = ["###"] + ["#.#"] * MAX_LAYOUT_SIDE + ["#E#"]
    with pytest.raises(LayoutError, match=f"{MAX_LAYOUT_SIDE + 2} rows"):
        parse("\n".join(tall), "tall")


def test_huge_integers_get_the_bound_not_a_wrong_kind():
    # 10**23 is an integer >= 0: the message said "must be an integer >= 0"
    with pytest.raises(ValueError, match=f"seed must be at most {MAX_SEED} ") as err:
        check_seed(10**23)
    assert "got 100000000000000000000000" in str(err.value)
    with pytest.raises(ValueError, match=r"a 401-digit integer"):
        check_count("episodes", 10**400, 1000)
    with pytest.raises(ValueError, match=r"x must be a finite number, got a 401-digit integer"):
        check_number("x", 10**400)
    with pytest.raises(ValueError, match=r"in \[0, 4294967295\]"):  # whole bounds in full
        check_number("n", 2**40, 0, MAX_SEED, integer=True)
    assert check_seed(MAX_SEED) == MAX_SEED and check_count("n", 7, 7) == 7


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["render", "--episodes", "1000000"], "--episodes must be at most 1000 (episodes in one"),
        (
            ["render", "--max-steps", str(10**12)],
            f"--max-steps must be at most {MAX_EPISODE_STEPS}",
        ),
        (["render", "--seed", str(2**32)], f"--seed must be at most {MAX_SEED}"),
        (
            ["evaluate", "random", "--env", "robolab/CartPole-v0", "--episodes", str(10**9)],
            "--episodes must be at most 100000 (episodes to evaluate)",
        ),
        (
            ["evaluate", "random", "--env", "robolab/CartPole-v0", "--seed", str(10**20)],
            f"--seed must be at most {MAX_SEED}",
        ),
        (
            ["plan", "--layout", "random-6x6", "--seed", str(10**23)],
            f"seed must be at most {MAX_SEED}",
        ),
        (["plan", "--robots", "100"], "--robots must be 1 to 4"),
        (["plan", "--layout", "random-33x8"], "at most 32x32"),
        (
            ["train", "--env", "robolab/CartPole-v0", "--algo", "q-learning", "--seed", str(2**32)],
            f"seed must be at most {MAX_SEED}",
        ),
        (
            [
                "train",
                "--env",
                "robolab/CartPole-v0",
                "--algo",
                "q-learning",
                "--episodes",
                str(10**9),
            ],
            "episodes must be at most 10000000 (training episodes)",
        ),
        (
            ["train", "--env", "robolab/CartPole-v0", "--algo", "ppo", "--timesteps", str(10**12)],
            "n_timesteps must be at most 10000000000 (training env steps)",
        ),
        (
            [
                "train",
                "--env",
                "robolab/CartPole-v0",
                "--algo",
                "q-learning",
                "env_kwargs.frame_skip=1000000000",
            ],
            f"frame_skip must be at most {MAX_FRAME_SKIP}",
        ),
        (["estimate", "--runs", str(10**9), "--steps", "500"], "more than this machine's"),
    ],
)
def test_cli_counts_past_their_bound_are_one_line_before_any_work(argv, words, tmp_path, capsys):
    if argv[0] == "train":
        argv = [*argv, "--runs", str(tmp_path / "runs")]
    if argv[0] == "render":
        argv = [*argv, "--out", str(tmp_path / "v.mp4")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "runs").exists() and not (tmp_path / "v.mp4").exists()


def test_plan_on_a_map_file_past_the_bound_is_one_line(tmp_path, capsys):
    room = tmp_path / "huge.txt"
    side = MAX_LAYOUT_SIDE + 1
    room.write_text(
        "\n".join(["#" * side] + ["#" + "." * (side - 2) + "#"] * 3 + ["#E" + "#" * (side - 2)])
    )
    assert main(["plan", "--layout", str(room)]) == 2
    assert f"at most {MAX_LAYOUT_SIDE} x {MAX_LAYOUT_SIDE}" in capsys.readouterr().err
