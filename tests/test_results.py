"""The results tables are the benchmarks' own output: every generated file is what
``make results`` makes from the committed ``benchmarks/results/*.jsonl``, and the machinery
that makes them (runs, rows, history, the README's block, the writer) does what it says."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import _pages  # noqa: E402
import _record  # noqa: E402
import _tables  # noqa: E402
from _tables import Column, Page, Table  # noqa: E402

# --- the committed tables --------------------------------------------------------------------


def test_every_generated_table_is_what_the_committed_results_give() -> None:
    """The docs' tables and the README's headline block are what `make results` makes."""
    out, skipped = _tables.generated()
    assert skipped == []
    assert ROOT / "README.md" in out
    stale = [str(p.relative_to(ROOT)) for p in _tables.stale(out)]
    assert stale == [], "run `make results` and commit what it writes"


def test_every_results_file_has_a_page_and_every_page_is_generated() -> None:
    # a results file nobody turns into a table is a measurement nobody sees: declare its page
    # in benchmarks/_pages.py (see its docstring)
    shown = {s for page in _pages.PAGES.values() for s in page.scripts}
    unshown = {p.stem for p in _tables.RESULTS.glob("*.jsonl")} - shown
    assert unshown == set(), "results files without a page in benchmarks/_pages.py"
    generated = {p.stem for p in _tables.DOCS_RESULTS.glob("*.md") if _tables.is_generated(p)}
    assert generated == set(_pages.PAGES)
    # and every page is on the results page
    results_page = _tables.RESULTS_PAGE.read_text()
    assert [s for s in _pages.PAGES if f"_results/{s}.md" not in results_page] == []


def test_every_benchmark_script_records_through_the_one_writer() -> None:
    scripts = sorted((ROOT / "benchmarks").glob("[!_]*.py"))
    assert len(scripts) > 10
    for path in scripts:
        text = path.read_text()
        imported = re.search(r"^from _record import (.+)$", text, flags=re.M)
        assert imported and {"add_arguments", "record"} <= set(
            re.findall(r"\w+", imported.group(1))
        ), f"{path.name}: measurements go through _record.record"
        assert re.search(r"add_arguments\(\w+\)", text), f"{path.name}: no --no-record"
        # its lines go through record(), never printed by the script itself
        assert not re.search(r"print\(\s*json\.dumps", text), path.name


def test_a_table_that_differs_from_its_results_is_found(tmp_path: Path) -> None:
    results, pages_dir = tmp_path / "results", tmp_path / "pages"
    results.mkdir()
    pages_dir.mkdir()
    _write(results, "s", [_line("t", measurement="speed", env="A", rate=100, cost=0.5)])
    pages = {"s": Page("s", (TABLE,))}
    out, _ = _tables.generated(results, pages_dir, tmp_path / "README.md", pages, ())
    for path, text in out.items():
        path.write_text(text)
    assert _tables.stale(out) == []
    page = pages_dir / "s.md"
    page.write_text(page.read_text().replace("| A | 100 |", "| A | 120 |"))
    assert _tables.stale(out) == [page]


def test_every_committed_line_says_when_where_and_how() -> None:
    for path in sorted(_tables.RESULTS.glob("*.jsonl")):
        for line in _tables.read_lines(path):
            where = f"{path.name}: {json.dumps(line)[:120]}"
            assert line.get("date") and line.get("commit") and line.get("command"), where
            if "source" in line:
                assert "its JSON lines were not kept" in line["source"], where
                assert line["commit"] in line["source"] and line["date"][:10] in line["source"]
            else:
                assert line["machine"]["cores"] and line["machine"]["cpu"], where


def test_a_generated_page_names_its_sources_on_its_first_line() -> None:
    for path in _tables.DOCS_RESULTS.glob("*.md"):
        if _tables.is_generated(path):
            first = path.read_text().splitlines()[0]
            assert f"benchmarks/results/{path.stem}.jsonl" in first and "make results" in first


# --- runs ------------------------------------------------------------------------------------


def _line(started: str | None, commit: str = "abc1234", command: str = "python b.py", **fields):
    line = {**fields, "date": "2026-12-24T09:00:00+00:00", "commit": commit, "command": command}
    if started is not None:
        line["started"] = started
    line.setdefault("machine", {"cores": 2, "cpu": "CPU X"})
    return line


def test_a_run_is_the_consecutive_lines_of_one_invocation() -> None:
    lines = [
        _line("t1", measurement="a"),
        _line("t1", measurement="b"),
        _line("t2", measurement="a"),  # the same command again: another run
        _line(None, measurement="a"),  # before `started` existed: command and commit
        _line(None, measurement="b"),
        _line(None, command="python b.py --only a", measurement="a"),
        _line("t1", measurement="c"),  # not consecutive with the first run
    ]
    runs = _tables.group_runs(lines)
    assert [len(r.lines) for r in runs] == [2, 1, 2, 1, 1]
    assert [r.index for r in runs] == [0, 1, 2, 3, 4]


def test_a_bad_line_is_named_by_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "x.jsonl"
    path.write_text('{"a": 1}\n\n{"a": \n')
    with pytest.raises(_tables.ResultsError, match=r"x\.jsonl:3: not a JSON line"):
        _tables.read_lines(path)
    path.write_text("[1, 2]\n")
    with pytest.raises(_tables.ResultsError, match=r"x\.jsonl:1: a JSON object"):
        _tables.read_lines(path)


def test_make_results_names_the_damaged_line(tmp_path: Path, monkeypatch, capsys) -> None:
    results, pages_dir = tmp_path / "results", tmp_path / "pages"
    results.mkdir()
    pages_dir.mkdir()
    monkeypatch.setattr(_tables, "RESULTS", results)
    monkeypatch.setattr(_tables, "DOCS_RESULTS", pages_dir)
    monkeypatch.setattr(_tables, "README", tmp_path / "README.md")
    good = json.dumps(_line("t", measurement="baseline", policy="exact", layout="seed-office"))
    (results / "cleaner.jsonl").write_text(good + "\n" + good[:-9] + "\n")
    # --check: were the paths not redirected, nothing of the repository would be written
    assert _tables.main(["--check"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("make results: error: ")
    assert "cleaner.jsonl:2: not a JSON line" in err and "Traceback" not in err


# --- rows and history ------------------------------------------------------------------------

TABLE = Table(
    "t",
    where={"measurement": "speed"},
    key=("env",),
    columns=(
        Column("env", "env"),
        Column("steps/s", "rate", _tables.num(), history=True),
        Column("cost", "cost", _tables.sig),
    ),
)


def _runs(*lines):
    return _tables.group_runs(lines)


def test_a_row_is_the_newest_line_that_measured_it() -> None:
    runs = _runs(
        _line("t1", "c1", measurement="speed", env="A", rate=100, cost=1.0),
        _line("t1", "c1", measurement="speed", env="B", rate=200, cost=2.0),
        _line("t1", "c1", measurement="other", env="A", rate=5),
        _line("t2", "c2", "python b.py --only A", measurement="speed", env="A", rate=150),
    )
    rows = TABLE.rows(runs)
    assert [(r.line["env"], r.line["rate"], r.run.index) for r in rows] == [
        ("A", 150, 1),
        ("B", 200, 0),
    ]
    text = TABLE.render(runs)
    # A's figure replaced one of another commit: shown beside it, with its date and commit
    assert "| A | 150 | 100 (2026-12-24, `c1`) | - |" in text
    assert "| B | 200 | - | 2 |" in text
    # rows of two runs: each says which, and each run its command
    assert text.splitlines()[0].endswith("| measured |")
    assert "`python b.py --only A`" in text and "`python b.py`" in text
    assert "Before: 2026-12-24, `c1`: measured 2026-12-24 09:00 UTC on 2 cores (CPU X)" in text


def test_a_run_again_on_the_same_commit_renews_a_figure_without_history() -> None:
    runs = _runs(
        _line("t0", "c0", measurement="speed", env="A", rate=90),
        _line("t1", "c1", measurement="speed", env="A", rate=100),
        _line("t2", "c1-dirty", measurement="speed", env="A", rate=110),
    )
    (row,) = TABLE.rows(runs)
    assert row.line["rate"] == 110 and row.earlier[0]["rate"] == 90
    (row,) = TABLE.rows(runs[1:])
    assert row.earlier is None
    assert ": before" not in TABLE.render(runs[1:])


def test_a_figure_the_earlier_line_did_not_measure_has_nothing_beside_it() -> None:
    runs = _runs(
        _line("t0", "c0", measurement="speed", env="A", cost=1.0),
        _line("t1", "c1", measurement="speed", env="A", rate=100, cost=2.0),
    )
    assert "| A | 100 | - | 2 |" in TABLE.render(runs)


def test_two_runs_of_one_day_and_commit_are_told_apart() -> None:
    runs = _runs(
        _line("t1", measurement="speed", env="A", rate=1, command="python b.py --only A"),
        _line("t2", measurement="speed", env="B", rate=2, command="python b.py --only B"),
    )
    text = TABLE.render(runs)
    assert "| A | 1 | - | 2026-12-24, `abc1234` (1) |" in text
    assert "| B | 2 | - | 2026-12-24, `abc1234` (2) |" in text
    assert "2026-12-24, `abc1234` (2): measured 2026-12-24 09:00 UTC" in text
    assert text.count("`python b.py --only B`") == 1


def test_figures_from_a_run_that_was_not_kept_say_so() -> None:
    source = "README.md at commit c0 (2026-12-10): measured then, its JSON lines were not kept"
    old = _line(None, "c0", measurement="speed", env="A", rate=80, source=source, machine=None)
    text = TABLE.render(_runs(old))
    assert f"Not re-run: {source}; on a machine not recorded: `python b.py`." in text
    text = TABLE.render(_runs(old, _line("t1", "c1", measurement="speed", env="A", rate=100)))
    assert "| A | 100 | 80 (2026-12-24, `c0`, not re-run) | - |" in text


def test_a_table_not_measured_yet_says_how_to_measure_it(tmp_path: Path) -> None:
    assert TABLE.render(_runs(_line("t", measurement="other"))) is None
    part = Table("p", where={"measurement": "part"}, key=(), columns=(), command="python b.py -p")
    page = Page("nothing", (TABLE, part))
    assert not page.measured(tmp_path)
    text = page.render(tmp_path)
    assert (
        "<!-- table t -->\nNot measured yet: `python benchmarks/nothing.py` measures it "
        "(into `benchmarks/results/nothing.jsonl`).\n<!-- /table t -->"
    ) in text
    assert "Not measured yet: `python b.py -p`" in text
    out, skipped = _tables.generated(
        tmp_path, tmp_path / "pages", tmp_path / "README.md", {"nothing": page}, ()
    )
    assert out == {tmp_path / "pages" / "nothing.md": text} and skipped == []


def test_a_page_is_its_tables_between_markers(tmp_path: Path) -> None:
    lines = [_line("t", measurement="speed", env="A", rate=1, cost=0.5)]
    (tmp_path / "s.jsonl").write_text("".join(json.dumps(li) + "\n" for li in lines))
    text = Page("s", (TABLE,)).render(tmp_path)
    assert text.splitlines()[0].startswith(_tables.GENERATED_MARK)
    assert "benchmarks/results/s.jsonl" in text.splitlines()[0]
    assert "<!-- table t -->\n| env | steps/s | cost |" in text and "<!-- /table t -->" in text


def test_repeats_in_a_run_make_one_row() -> None:
    table = Table(
        "c",
        where={"measurement": "compare"},
        key=("plots",),
        columns=(Column("s", "command_seconds", _tables.sig), Column("n", "repeats")),
        combine=_pages._over_repeats,
    )
    runs = _runs(
        *[
            _line("t", measurement="compare", plots="none", command_seconds=s, target_seconds=5.0)
            for s in (4.0, 6.0, 5.5)
        ]
    )
    (row,) = table.rows(runs)
    assert row.line["command_seconds"] == {"min": 4.0, "max": 6.0, "median": 5.5}
    assert row.line["repeats"] == 3 and row.line["under_target"] == 1


def test_a_one_row_table_can_read_down() -> None:
    table = Table(
        "r",
        where={"measurement": "reset"},
        key=("measurement",),
        transpose=True,
        columns=(Column("a reset", "ms", _tables.as_written(" ms"), history=True),),
    )
    runs = _runs(
        _line("t0", "c0", measurement="reset", ms=16), _line("t1", "c1", measurement="reset", ms=3)
    )
    text = table.render(runs)
    assert (
        "| what | figure | before |" in text
        and "| a reset | 3 ms | 16 ms (2026-12-24, `c0`) |" in text
    )


def test_cells_keep_the_table_whole() -> None:
    table = Table("p", where={}, key=("t",), columns=(Column("target", "t"),))
    assert "| \\|z\\| < 3 |" in table.render(_runs(_line("x", t="|z| < 3")))


# --- the README's block ----------------------------------------------------------------------

START, END = _tables.HEADLINE_MARKERS


def test_the_readme_block_is_replaced_between_its_markers() -> None:
    text = f"# x\n\n{START}\nold table\n{END}\n\nmore\n"
    assert _tables.replace_block(text, "new") == f"# x\n\n{START}\nnew\n{END}\n\nmore\n"
    assert _tables.replace_block("# no markers\n", "new") is None
    with pytest.raises(_tables.ResultsError, match="in that order"):
        _tables.replace_block(f"{END}\n{START}\n", "new")
    with pytest.raises(_tables.ResultsError):
        _tables.replace_block(f"{START}\n", "new")


def test_a_readme_without_markers_is_left_alone_with_a_message(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# robolab\n")
    out, skipped = _tables.generated(tmp_path, tmp_path, readme, {}, _pages.HEADLINE)
    assert readme not in out
    assert any("no <!-- results:headline -->" in s for s in skipped)
    readme.write_text(f"# robolab\n\n{START}\n{END}\n")
    out, _ = _tables.generated(tmp_path, tmp_path, readme, {}, _pages.HEADLINE)
    # no results: every row says what measures it, and nothing is made up
    rows = [li for li in out[readme].splitlines() if li.startswith("| [")]
    assert len(rows) == len(_pages.HEADLINE)
    assert all("| not measured yet: `python benchmarks/" in row for row in rows)
    assert "Measured" not in out[readme]


def test_headings_give_the_anchors_github_gives_them(tmp_path: Path) -> None:
    assert (
        _tables.github_anchor("Stepping the envs (`benchmarks/env_step.py`)")
        == "stepping-the-envs-benchmarksenv_steppy"
    )
    assert (
        _tables.github_anchor("The cleaner: speed, exact optima")
        == "the-cleaner-speed-exact-optima"
    )
    page = tmp_path / "results.md"
    page.write_text("# Results\n\n(x)=\n## Speed (`benchmarks/env_step.py`)\n\ntext\n")
    assert _tables.sections(page) == {"env_step": "speed-benchmarksenv_steppy"}
    row = _tables.Headline("speed", "cleaner", lambda runs: None)
    with pytest.raises(_tables.ResultsError, match="no heading naming `benchmarks/cleaner.py`"):
        _tables.headline([row], tmp_path, page)


def _write(folder: Path, script: str, lines: list[dict]) -> None:
    (folder / f"{script}.jsonl").write_text("".join(json.dumps(li) + "\n" for li in lines))


def test_the_headline_reads_each_benchmarks_newest_figures(tmp_path: Path) -> None:
    summary = {
        "measurement": "learned_summary",
        "policy": "known",
        "mode": "sample",
        "seeds": [0, 1, 2],
    }
    _write(
        tmp_path,
        "learn_cleaner",
        [
            _line("t0", "c0", **summary, layout="seed-room-a", mean_time_to_goal={"median": 80.0}),
            _line(
                "t1",
                **summary,
                layout="seed-room-a",
                mean_time_to_goal={"median": 71.0},
                time_over_boustrophedon={"median": 0.86},
                reached_fraction={"median": 1.0},
            ),
            _line(
                "t1",
                **summary,
                layout="seed-office",
                mean_time_to_goal={"median": 438.5},
                time_over_boustrophedon={"median": 1.09},
                reached_fraction={"median": 0.85},
            ),
            # another policy, and the shipped one in the other mode: not the headline's figure
            _line("t1", **{**summary, "policy": "unknown"}, layout="seed-room-a"),
            _line("t1", **{**summary, "mode": "deterministic"}, layout="seed-office"),
        ],
    )
    comparison = {"measurement": "comparison", "noise_scale": 1.0, "mode": "open-loop"}
    _write(
        tmp_path,
        "estimation",
        [
            _line("t", **comparison, estimator="kf", rmse={"x_dot": 0.0255, "theta_dot": 0.0381}),
            _line("t", **comparison, estimator="fd", rmse={"x_dot": 0.141, "theta_dot": 0.144}),
        ],
    )
    baseline = {"measurement": "baseline", "policy": "exact", "reached_goal": True}
    _write(
        tmp_path,
        "cleaner",
        [
            _line("t", **baseline, layout="seed-room-a", simulated_seconds=53.95),
            _line("t", **baseline, layout="seed-office", simulated_seconds=243.7),
        ],
    )
    text = _tables.headline(_pages.HEADLINE, tmp_path)
    rows = {li.split("](")[0].lstrip("| ["): li for li in text.splitlines() if li.startswith("| [")}
    learned = next(v for k, v in rows.items() if k.startswith("learned cleaner"))
    assert (
        "| 71.0 s / 438.5 s (0.86x / 1.09x the boustrophedon follower's; 100 % / 85 % of the "
        "episodes reach 95 %; median of 3 seeds) |"
    ) in learned
    assert "(docs/results.md#learning-to-clean-benchmarkslearn_cleanerpy)" in learned
    assert "Kalman filter 0.0255 m/s and 0.0381 rad/s; finite differences 0.141 m/s" in text
    exact = next(v for k, v in rows.items() if k.startswith("exact-walk follower"))
    assert exact.endswith("| 53.95 s / 243.7 s | 2 |")
    # each run once, numbered, with when, the machine, the commit and the command
    notes = [li for li in text.splitlines() if li[:3] in ("1. ", "2. ", "3. ")]
    assert notes[1] == (
        "2. Measured 2026-12-24 09:00 UTC on 2 cores (CPU X), commit `abc1234`: `python b.py`."
    )
    assert len(notes) == 3
    # no results of a benchmark: its row says what measures it, no figure is made up
    bous = next(v for k, v in rows.items() if k.startswith("boustrophedon"))
    assert bous.endswith("| not measured yet: `python benchmarks/cleaner.py` | - |")
    assert "IQM of the last evaluation](docs/results.md#sweeps" in text


# --- the writer ------------------------------------------------------------------------------


def test_a_smoke_run_prints_without_appending(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(_record, "RESULTS", tmp_path)
    monkeypatch.setattr(_record, "_disabled", False)
    monkeypatch.setenv(_record.NO_RECORD, "1")
    line = _record.record("demo", measurement="x", value=1)
    assert json.loads(capsys.readouterr().out)["value"] == 1 and line["benchmark"] == "demo"
    assert not (tmp_path / "demo.jsonl").exists()
    monkeypatch.delenv(_record.NO_RECORD)
    _record.record("demo", measurement="x", value=2)
    _record.record("demo", measurement="y", value=3)
    written = _tables.read_lines(tmp_path / "demo.jsonl")
    assert [li["value"] for li in written] == [2, 3]
    assert written[0]["started"] == written[1]["started"]  # one run
    import argparse

    parser = argparse.ArgumentParser()
    _record.add_arguments(parser)
    assert parser.parse_args(["--no-record"]).no_record is True
    try:
        _record.record("demo", measurement="z", value=4)
        assert len(_tables.read_lines(tmp_path / "demo.jsonl")) == 2
    finally:
        _record._disabled = False


def test_the_command_is_the_line_typed_at_the_repository_top() -> None:
    argv = ["/somewhere/else/benchmarks/team.py", "--only", "", "--run", "R"]
    assert _record.command(argv) == "python benchmarks/team.py --only '' --run R"


def test_appended_results_do_not_make_the_commit_dirty(tmp_path: Path) -> None:
    def git(*args: str) -> None:
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    git("init", "-q")
    git("config", "user.email", "t@example.com")
    git("config", "user.name", "t")
    (tmp_path / "benchmarks" / "results").mkdir(parents=True)
    (tmp_path / "benchmarks" / "results" / "a.jsonl").write_text("{}\n")
    (tmp_path / "code.py").write_text("x = 1\n")
    git("add", ".")
    git("commit", "-qm", "c")
    head = subprocess.run(
        ["git", "-C", str(tmp_path), "rev-parse", "--short", "HEAD"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    (tmp_path / "benchmarks" / "results" / "a.jsonl").write_text("{}\n{}\n")
    assert _record.commit(tmp_path / "benchmarks") == head
    (tmp_path / "code.py").write_text("x = 2\n")
    assert _record.commit(tmp_path / "benchmarks") == head + "-dirty"
    outside = tmp_path.parent / f"{tmp_path.name}-outside"
    outside.mkdir()
    assert _record.commit(outside) is None
