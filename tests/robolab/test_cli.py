from __future__ import annotations

import json
import subprocess
import sys

import imageio_ffmpeg
import pytest

import robolab
from robolab.cli import main


def test_envs_json_lists_every_id(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["envs", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    teams = ["robolab/TeamGrid-v0", "robolab/TeamCleaner-v0", "robolab/TeamCleanerTiles-v0"]
    assert [row["id"] for row in out["envs"]] == list(robolab.ENV_IDS) + teams
    cartpole = out["envs"][0]
    assert cartpole["action_space"] == "Discrete(2)" and cartpole["max_episode_steps"] == 500
    tiles = out["envs"][-1]  # a team: one robot's spaces, CleanerTiles-v0's
    assert tiles["robots"] == 2 and tiles["action_space"] == "Discrete(4)"
    single = next(r for r in out["envs"] if r["id"] == "robolab/CleanerTiles-v0")
    assert tiles["observation_space"] == single["observation_space"]


def test_envs_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    for env_id in robolab.ENV_IDS:
        assert env_id in out
    assert "Dict(maps: Box(12, 16, 16) uint8, vector: Box(12,) float32)" in out
    # one column each: the action column starts at the same place on every row
    lines = out.splitlines()
    starts = {line.index("Box(2,)") for line in lines if "Cleaner-v" in line}
    assert len(starts) == 1


def test_render_writes_the_video_and_says_where(tmp_path, capsys) -> None:
    out = tmp_path / "lqr.gif"
    code = main(
        [
            "render",
            "--env",
            "robolab/CartPoleContinuous-v0",
            "--policy",
            "lqr",
            "--episodes",
            "1",
            "--seed",
            "3",
            "--max-steps",
            "120",
            "--out",
            str(out),
            "--width",
            "96",
            "--height",
            "64",
            "--json",
        ]
    )
    assert code == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["path"] == str(out) and stats["returns"] == [120.0]
    reader = imageio_ffmpeg.read_frames(str(out))
    next(reader)
    assert sum(1 for _ in reader) == stats["frames"] == 121


def _refused(argv: list[str], tmp_path, capsys, monkeypatch) -> str:
    """Stderr of `robolab ARGV` run in tmp_path, which must exit 2 (bad input)."""
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    return capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["render", "--env", "robolab/Nope-v0"], "unknown env 'robolab/Nope-v0'"),
        (["render", "--policy", "ppo"], "unknown policy 'ppo'"),
        (["render", "--episodes", "0"], "--episodes must be >= 1"),
        (["render", "--out", "video.avi"], "must end in .mp4 or .gif"),
        (["render", "--camera", "top"], "no camera named 'top'"),
    ],
)
def test_bad_input_is_one_clear_line(argv, message, tmp_path, capsys, monkeypatch) -> None:
    err = _refused(argv, tmp_path, capsys, monkeypatch)
    assert message in err and "Traceback" not in err


def test_console_script_help() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "robolab.cli", "--help"], capture_output=True, text=True, check=True
    )
    for command in ("envs", "render", "demo"):
        assert command in result.stdout


def test_plan_json_gives_the_proven_optimum(capsys) -> None:
    assert main(["plan", "--layout", "seed-room-a", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["exact"]["moves"] == out["exact"]["lower_bound"] == 34
    assert out["exact"]["optimal"] is True
    assert out["boustrophedon"]["moves"] >= out["exact"]["moves"]
    assert "maze" not in out


def test_plan_maze_both_ways(capsys) -> None:
    assert main(["plan", "--layout", "seed-maze"]) == 0
    text = capsys.readouterr().out
    assert "proven optimal" in text
    assert "entry->exit 18 moves, exit->entry 18 moves, mean 18.0" in text


def test_plan_refuses_a_bad_layout_clearly(capsys, tmp_path) -> None:
    bad = tmp_path / "room.txt"
    bad.write_text("#####\n#.#.#\n##E##\n")
    assert main(["plan", "--layout", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "cannot be reached" in err and "row 2, column 4" in err


def test_render_the_grid_and_the_cleaner(tmp_path, capsys) -> None:
    grid = tmp_path / "grid.gif"
    assert (
        main(
            [
                "render",
                "--env",
                "robolab/GridRoom-v0",
                "--layout",
                "seed-maze",
                "--out",
                str(grid),
                "--json",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["frames"] > 1
    clean = tmp_path / "clean.mp4"
    code = main(
        [
            "render",
            "--env",
            "robolab/Cleaner-v0",
            "--policy",
            "exact",
            "--layout",
            "empty-6x6",
            "--width",
            "160",
            "--height",
            "120",
            "--out",
            str(clean),
            "--max-steps",
            "80",
            "--json",
        ]
    )
    assert code == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["lengths"] == [80] and stats["frames"] == 81
    assert stats["returns"][0] > 0  # the exact walk cleans from the first steps
    assert main(["render", "--env", "robolab/GridRoom-v0", "--camera", "top"]) == 2
    assert "no cameras" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        # gymnasium.error.Error from env.reset(seed=-1)
        (["evaluate", "random", "--env", "robolab/CartPole-v0", "--seed", "-1"], "seed"),
        # a built-in policy for another env: refused, naming the envs it fits
        (
            ["evaluate", "exact", "--env", "robolab/CartPole-v0", "--episodes", "1"],
            "'exact' drives the continuous cleaner (robolab/Cleaner-v0), not robolab/CartPole-v0",
        ),
        (
            ["evaluate", "lqr", "--env", "robolab/Cleaner-v0", "--episodes", "1"],
            "'lqr' drives the cart-pole envs",
        ),
        # checked before any GL setup
        (["render", "--width", "100000"], "video width 100000 is out of range: choose 16 to 4096"),
        (["render", "--height", "8"], "video height 8 is out of range"),
        (["plan", "--time-limit", "0"], "--time-limit must be a positive number"),
    ],
)
def test_more_bad_input_is_one_clear_line(argv, message, tmp_path, capsys, monkeypatch) -> None:
    err = _refused(argv, tmp_path, capsys, monkeypatch)
    assert message in err.lower() if message == "seed" else message in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_a_binary_layout_file_is_named_as_not_a_text_layout(tmp_path, capsys) -> None:
    picture = tmp_path / "room.png"
    picture.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    assert main(["plan", "--layout", str(picture)]) == 2
    err = capsys.readouterr().err
    assert f"{picture} is not a text layout" in err and "codec" not in err


def _library_error(kind: str) -> BaseException:
    import pickle
    import zipfile

    import gymnasium
    import yaml

    try:
        yaml.safe_load("a: [1, 2\nb: }")
    except yaml.YAMLError as err:
        yaml_error = err
    return {
        "gymnasium": gymnasium.error.Error("Seed must be a non-negative integer, not -1"),
        "yaml": yaml_error,
        "zip": zipfile.BadZipFile("File is not a zip file"),
        "eof": EOFError("Ran out of input"),
        "pickle": pickle.UnpicklingError("invalid load key, 'x'."),
    }[kind]


@pytest.mark.parametrize("kind", ["gymnasium", "yaml", "zip", "eof", "pickle"])
def test_library_input_errors_are_one_line_exit_2(kind, capsys, monkeypatch) -> None:
    import robolab.cli as cli

    def broken(args):
        raise _library_error(kind)

    monkeypatch.setattr(cli.envs, "run", broken)
    assert main(["envs"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("robolab envs: error: ") and len(err.strip().splitlines()) == 1
    if kind == "yaml":  # where it is wrong, not the parser's excerpt of the text
        assert "not valid YAML: expected ',' or ']', but got ':' at line 2, column 2" in err
        assert "<unicode string>" not in err and "^" not in err


def test_a_yaml_error_from_a_file_names_the_file(tmp_path, capsys, monkeypatch) -> None:
    import yaml

    import robolab.cli as cli

    bad = tmp_path / "settings.yaml"
    bad.write_text("a: [1, 2\nb: }")

    def broken(args):
        with bad.open() as f:
            yaml.safe_load(f)

    monkeypatch.setattr(cli.envs, "run", broken)
    assert main(["envs"]) == 2
    assert f"not valid YAML: {bad}: " in capsys.readouterr().err


@pytest.mark.parametrize("bug", [AttributeError, TypeError, KeyError])
def test_bugs_stay_loud(bug, monkeypatch) -> None:
    import robolab.cli as cli

    def broken(args):
        raise bug("a bug in our code")

    monkeypatch.setattr(cli.envs, "run", broken)
    with pytest.raises(bug):
        main(["envs"])


def _assert_planned_walk(exact: dict, layout) -> None:
    """``exact`` (plan --json's walk) covers ``layout`` from its entrance, and its proof
    status agrees with its bound: optimal exactly when the moves meet the bound, else the
    time limit ran out and the gap is the one proven."""
    from robolab.planning import check_walk, covers, trivial_lower_bound

    tiles = [tuple(t) for t in exact["tiles"]]
    check_walk(layout, tiles)
    assert covers(layout, tiles) and tiles[0] == tiles[-1] == layout.entrance
    assert exact["moves"] == len(tiles) - 1 >= exact["lower_bound"]
    assert exact["lower_bound"] >= trivial_lower_bound(layout)
    assert exact["optimal"] == (exact["moves"] == exact["lower_bound"])
    if not exact["optimal"]:
        gap = exact["certificate"]["gap"]
        assert exact["certificate"]["status"] == "time limit"
        assert gap == pytest.approx(1 - exact["lower_bound"] / exact["moves"]) and gap > 0


def test_plan_on_a_huge_room_keeps_its_time_limit(tmp_path, capsys) -> None:
    import time

    from robolab.layouts import parse

    rows = ["#" * 150] + ["#" + "." * 148 + "#"] * 148 + ["#E" + "#" * 148]
    room = tmp_path / "huge.txt"
    room.write_text("\n".join(rows) + "\n")
    start = time.perf_counter()
    code = main(["plan", "--layout", str(room), "--time-limit", "2", "--json"])
    elapsed = time.perf_counter() - start
    # Whether a machine finds the optimum in the limit or not (the lawn-mower walk of this
    # empty room is optimal when it is made in time), the walk is a covering walk and says
    # which it is.
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    _assert_planned_walk(result["exact"], parse("\n".join(rows)))
    # The solver's own clock: 2 s, plus what runs between two of its looks at the clock
    # (0.2 s here; as in test_planning's HUGE_SLACK).
    assert result["exact"]["seconds"] < 2 + 1.5
    # The command also reads the map and writes the walk (up to 43,811 tiles) as JSON, which
    # no limit bounds: 1 s here, 3 s with 10 processes on these 2 cores. Minutes would fail.
    assert elapsed < 2 + 20.0


def test_plan_out_of_time_gives_the_best_walk_and_its_gap(capsys) -> None:
    # In 1 ms no machine runs a MILP round on seed-office: its bound stays the trivial 130,
    # below its optimum of 144, so the walk cannot be proven optimal on any machine.
    from robolab.layouts import get_layout

    assert main(["plan", "--layout", "seed-office", "--time-limit", "0.001", "--json"]) == 0
    exact = json.loads(capsys.readouterr().out)["exact"]
    _assert_planned_walk(exact, get_layout("seed-office"))
    assert not exact["optimal"] and exact["lower_bound"] == 130 and exact["moves"] >= 144
    assert main(["plan", "--layout", "seed-office", "--time-limit", "0.001"]) == 0
    out = capsys.readouterr().out
    assert "not proven optimal (lower bound 130)" in out
    assert "time limit: the exact solver ran out of time after 0.001 s; best walk" in out


def test_render_on_a_full_disk_says_so_and_leaves_no_file(tmp_path, capsys, monkeypatch) -> None:
    """ffmpeg as a full disk leaves it (simulated: it reports ENOSPC and exits)."""
    from robolab.render import VideoWriter

    script = (
        "import sys; sys.stdin.buffer.read(1000); "
        "sys.stderr.write('av_interleaved_write_frame(): No space left on device\\n'); sys.exit(1)"
    )
    monkeypatch.setattr(
        VideoWriter, "_command", lambda self, w, h, out: [sys.executable, "-c", script]
    )
    out = tmp_path / "videos" / "clip.mp4"
    argv = ["render", "--policy", "lqr", "--max-steps", "30", "--out", str(out)]
    argv += ["--width", "96", "--height", "64"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"robolab render: error: no space left on {out.parent} while writing clip.mp4" in err
    assert "Broken pipe" not in err and "Errno" not in err and "Traceback" not in err
    assert list(out.parent.iterdir()) == []


def test_plan_and_evaluate_take_a_generated_room_by_seed(capsys) -> None:
    def plan(*argv: str) -> dict:
        assert main(["plan", "--json", *argv]) == 0
        return json.loads(capsys.readouterr().out)

    a, again, other = (
        plan("--layout", "random-6x6", "--seed", "3"),
        plan("--layout", "random-6x6", "--seed", "3"),
        plan("--layout", "random-6x6", "--seed", "4"),
    )

    def walk(result: dict) -> tuple:
        return result["exact"]["moves"], result["exact"]["tiles"]

    assert a["layout"] == "random-6x6@3" and walk(a) == walk(again)
    assert other["layout"] == "random-6x6@4" and walk(a) != walk(other)
    assert walk(plan("--layout", "random-6x6@3")) == walk(a)  # the name regenerates it
    assert main(["plan", "--layout", "random-3x3"]) == 2
    assert "random-3x3 is too small" in capsys.readouterr().err
    assert (
        main(
            [
                "evaluate",
                "random",
                "--env",
                "robolab/GridRoom-v0",
                "--layout",
                "random-6x6",
                "--seed",
                "3",
                "--episodes",
                "1",
                "--json",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["episodes"] == 1


def _ready_then_wait(conn) -> None:
    conn.send("ready")
    conn.recv()  # until terminated


def _catches_sigterm(pid: int) -> bool:
    import signal
    from pathlib import Path

    status = dict(
        line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
    )
    return bool(int(status["SigCgt"], 16) & (1 << (signal.SIGTERM - 1)))


def test_a_command_turns_sigterm_into_an_interrupt_and_its_forked_children_end_on_it() -> None:
    import multiprocessing as mp
    import os
    import signal

    from robolab.interrupts import Terminated, sigterm_as_interrupt

    ctx = mp.get_context("fork")
    with sigterm_as_interrupt():
        assert _catches_sigterm(os.getpid())
        parent, child = ctx.Pipe()
        process = ctx.Process(target=_ready_then_wait, args=(child,), daemon=True)
        process.start()
        assert parent.recv() == "ready"
        # The child does not inherit the handler: SIGTERM ends it (Python's pending signals,
        # which a new child clears, could otherwise lose one sent just after the fork).
        assert not _catches_sigterm(process.pid)
        process.terminate()
        process.join()
        assert process.exitcode == -signal.SIGTERM
        with pytest.raises(Terminated):  # os.kill runs the handler of a signal to itself
            os.kill(os.getpid(), signal.SIGTERM)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


# -- output paths: one clear line before any work ------------------------------------------------
@pytest.fixture
def read_only_dir(tmp_path):
    """A directory nobody may write to: a read-only tmpfs as root, else mode 0o500."""
    import os

    path = tmp_path / "locked"
    path.mkdir()
    if os.geteuid() == 0:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(path)])
        if done.returncode != 0:
            pytest.skip("cannot mount a read-only tmpfs here")
        yield path
        subprocess.run(["umount", str(path)], check=False)
    else:
        path.chmod(0o500)
        yield path
        path.chmod(0o700)


# Every command that writes: its arguments up to the output option, and the kind of output.
WRITERS = {
    "render": (["render", "--max-steps", "2", "--out"], "file"),
    "estimate": (["estimate", "--runs", "2", "--steps", "20", "--out"], "directory"),
    "compare": (["compare", "somewhere", "--out"], "directory"),
    "report": (["report", "somewhere", "--out"], "file"),
    "sweep": (["sweep", "spec.yaml", "--out"], "directory"),
    "train": (["train", "--env", "robolab/CartPole-v0", "--algo", "sarsa", "--runs"], "directory"),
    "demo": (["demo", "--out"], "directory"),
}
SUFFIX = {"render": "video.mp4", "report": "page.html"}


@pytest.mark.parametrize("command", list(WRITERS))
@pytest.mark.parametrize("case", ["wrong kind", "parent is a file", "read-only"])
def test_a_bad_output_path_is_one_line_before_any_work(
    command, case, tmp_path, read_only_dir, capsys, monkeypatch
) -> None:
    argv, kind = WRITERS[command]
    (tmp_path / "spec.yaml").write_text("env: robolab/CartPole-v0\nalgo: sarsa\nseeds: 1\n")
    (tmp_path / "a_file").write_text("not a directory")
    (tmp_path / "a_dir").mkdir()
    name = SUFFIX.get(command, "out")
    out, message = {
        "wrong kind": (
            ("a_dir", "--out a_dir is a directory: give a file to write, e.g. a_dir/name.")
            if kind == "file"
            else ("a_file", "a_file is a file, not a directory: give a directory")
        ),
        "parent is a file": (f"a_file/{name}", f"a_file/{name}: a_file is a file, not a directory"),
        "read-only": (f"{read_only_dir}/sub/{name}", f"{read_only_dir} cannot be written"),
    }[case]
    err = _refused([*argv, out], tmp_path, capsys, monkeypatch)
    assert message in err, err
    # one line, and nothing was done: no progress, no file, no directory
    assert len(err.strip().splitlines()) == 1 and err.startswith(f"robolab {command}: error: ")
    assert "[Errno" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_dir", "a_file", "locked", "spec.yaml"]
    assert list((tmp_path / "a_dir").iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["render", "--out", "clip.avi"], "--out clip.avi: the file name must end in .mp4 or .gif"),
        (["report", "somewhere", "--out", "page.txt"], "the file name must end in .html"),
    ],
)
def test_an_output_file_of_the_wrong_type_is_refused_first(
    argv, message, tmp_path, capsys, monkeypatch
) -> None:
    err = _refused(argv, tmp_path, capsys, monkeypatch)
    assert message in err and len(err.strip().splitlines()) == 1


def test_an_os_error_names_its_file_without_an_errno(capsys, monkeypatch) -> None:
    from robolab import cli

    def fail(args):
        raise NotADirectoryError(20, "Not a directory", "runs/a_file/x")

    monkeypatch.setattr(cli.plan, "run", fail)
    assert main(["plan"]) == 2
    assert capsys.readouterr().err == "robolab plan: error: runs/a_file/x: Not a directory\n"
