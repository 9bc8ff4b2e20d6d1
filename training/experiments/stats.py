"""Statistics across seeds with rliable: ``robolab compare``.

Agarwal et al., "Deep RL at the Edge of the Statistical Precipice" (NeurIPS 2021): with few
seeds a mean hides how unsure it is, so every aggregate here comes with a stratified
bootstrap confidence interval, computed by rliable itself: the resamples are drawn and the
intervals taken by ``rliable.library.get_interval_estimates`` (its ``StratifiedBootstrap``),
and every resample is scored by ``rliable.metrics``' definitions: ``aggregate_mean``,
``aggregate_median`` and ``aggregate_optimality_gap`` themselves, and :func:`iqm` and
:func:`probability_of_improvement`, NumPy forms of ``aggregate_iqm`` and
``probability_of_improvement`` that give the same numbers (to 1e-12; tested against rliable's
on ties and uneven run counts). rliable's two call scipy (``trim_mean``, ``mannwhitneyu``),
whose calls cost 0.2 to 2.8 ms each (most of it scipy's per-call argument handling), once per resample: that was most
of a comparison's time. The interval of every statistic is rliable's: ``benchmarks/sweep.py
--only compare`` checks compare's intervals against rliable's functions on the same numbers.

Resamples. The aggregates and the probability of improvement take :data:`REPS` (``reps``;
``poi_reps`` for the second), the drawn-only learning curves' band :data:`CURVE_REPS` and the
performance profiles' band :data:`PROFILE_REPS`; ``benchmarks/sweep.py --only stability``
measures how much the printed digits move between bootstrap seeds at those counts. ``reps``
and ``poi_reps`` are bounded by this machine's memory (:func:`bootstrap_bytes`: rliable keeps
every resample's statistics), and a long bootstrap reports its progress.

What is compared (:mod:`robolab.training.experiments.compare_inputs`, which reads it strictly): run directories,
each scored by its final evaluation (the last row of ``eval.csv``: ``mean_return``,
``mean_coverage`` or ``success_rate``) or its best; estimator comparisons (``comparison.json``,
as ``robolab estimate`` writes it, or each trial of an estimator sweep), one trial per estimator
scored by its RMSE of one state component (lower is better; the probability of improvement is
then P(X < Y)); the columns of a sweep's ``trials.csv`` as settings. A trial that cannot be
scored (a damaged, header-only or missing ``eval.csv``, a ``nan`` score, a copy of another
run...) stops the comparison with the file and line, or with ``skip_bad`` is left out and
listed; a sweep trial that did not finish is left out and listed.

Groups (:mod:`robolab.training.experiments.compare_groups`). By default runs are grouped by env and algo
(estimators by estimator). ``by`` names settings (dotted keys of ``config.yaml`` such as
``algo_kwargs.learning_rate`` or ``env_kwargs.layout``, or columns of ``trials.csv``): runs are
grouped by those values, and by env as well, since raw scores of different envs are not on one
scale. ``normalize="min-max"`` pools envs instead: each env's scores normalised per env, the
envs of a group rliable's tasks (a score matrix runs x tasks). Each group says how many trials
it found and how many it scored.

Per group: IQM, mean, median and optimality gap (``gamma`` the target) with 95 % intervals;
between groups the probability of improvement P(X > Y) with its interval; the timesteps and
episodes at which a run's evaluation first reached the target (median, quartiles, and how
many reached it); learning curves (IQM across seeds of the evaluations, with its interval).

rliable's bootstrap draws from NumPy's global generator (``np.random.choice``), whatever
``random_state`` it is given; :func:`compare` seeds that generator with ``seed`` for the
call and puts its state back afterwards, so a comparison is reproducible and leaves no trace.
"""

from __future__ import annotations

import contextlib
import csv
import difflib
import io
import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robolab.checks import check_in_memory, check_number
from robolab.fileio import atomic_write_text
from robolab.training.experiments import compare_groups as grouping
from robolab.training.experiments.compare_groups import NORMALIZATIONS
from robolab.training.experiments.compare_inputs import SCORES, LeftOut, Trial, collect, find_trials

__all__ = [
    "AGGREGATES",
    "NORMALIZATIONS",
    "SCORES",
    "Comparison",
    "LeftOut",
    "Trial",
    "CURVE_POINTS",
    "PLOTS",
    "CURVE_REPS",
    "POI_REPS",
    "PROFILE_REPS",
    "REPS",
    "aggregate_func",
    "compare",
    "find_trials",
    "global_seed",
    "iqm",
    "probability_of_improvement",
]

# The aggregates, in the order of rliable's examples (and of the arrays below).
AGGREGATES = ("iqm", "mean", "median", "optimality_gap")
AGGREGATE_TITLES = {
    "iqm": "IQM",
    "mean": "Mean",
    "median": "Median",
    "optimality_gap": "Optimality gap",
}
CONFIDENCE = 0.95
# The plots compare writes (compare_<name>.png).
PLOTS = ("aggregates", "profiles", "curves")
# Resamples per interval (see the module docstring): the aggregates' default; the
# probability of improvement's (at most ``reps``); the learning curves' band, drawn and not
# printed, at no more than CURVE_POINTS evaluations; the performance profiles' band.
REPS = 1000
POI_REPS = 1000
CURVE_REPS, CURVE_POINTS = 200, 20
PROFILE_REPS = 200


@contextlib.contextmanager
def global_seed(seed: int) -> Iterator[None]:
    """Seed NumPy's global generator (which rliable's bootstrap draws from) for a block, and
    put its state back after."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def _library():
    """``rliable.library``, with ``arch``'s package ``__init__`` put off until something asks
    for one of its names.

    rliable draws its resamples with ``arch.bootstrap``; importing that runs ``arch``'s
    ``__init__`` first, which imports ``arch``'s volatility models (``arch.univariate``, with
    statsmodels: about 400 modules and 1.2 s of the 3.3 s that importing rliable took here)
    that the bootstrap never uses. So unless ``arch`` is imported already, its package module
    is made without running ``__init__``, and a module ``__getattr__`` runs it the first time
    any other code asks the package for a name (``arch.arch_model``, ``arch.__version__``):
    the package stays whole for everyone else, only later.
    """
    import importlib.util
    import sys

    if "arch" not in sys.modules:
        spec = importlib.util.find_spec("arch")
        if spec is not None and spec.loader is not None and spec.submodule_search_locations:
            package = importlib.util.module_from_spec(spec)
            finished = False

            def __getattr__(name: str) -> Any:
                nonlocal finished
                if finished or name.startswith("__") and name not in ("__version__", "__all__"):
                    raise AttributeError(f"module 'arch' has no attribute {name!r}")
                finished = True
                spec.loader.exec_module(package)  # arch's own __init__, now
                return getattr(package, name)

            package.__getattr__ = __getattr__  # type: ignore[attr-defined]
            sys.modules["arch"] = package
    from rliable import library

    return library


def iqm(scores: np.ndarray) -> float:
    """``rliable.metrics.aggregate_iqm``: the 25 % trimmed mean of every run of every task
    (``scipy.stats.trim_mean(scores, 0.25, axis=None)``), without scipy's per-call cost."""
    flat = np.sort(np.ravel(scores))
    cut = int(0.25 * flat.size)
    return float(flat[cut : flat.size - cut].mean())


def _iqm_columns(scores: np.ndarray) -> np.ndarray:
    """:func:`iqm` of each ``scores[..., k]`` at once (the learning curves' points)."""
    flat = np.sort(scores.reshape(-1, scores.shape[-1]), axis=0)
    cut = int(0.25 * flat.shape[0])
    return flat[cut : flat.shape[0] - cut].mean(axis=0)


def probability_of_improvement(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """``rliable.metrics.probability_of_improvement``: per task the Mann-Whitney U of X over Y
    divided by ``n_x n_y`` (the fraction of pairs with X > Y, ties counting one half), averaged
    over tasks; (runs x tasks) matrices with the same tasks."""
    x, y = scores_x[:, None, :], scores_y[None, :, :]
    per_task = (x > y).mean(axis=(0, 1)) + 0.5 * (x == y).mean(axis=(0, 1))
    return float(np.mean(per_task))


def aggregate_func(gamma: float | None):
    """The four aggregates of a (runs x tasks) matrix as one array, the way rliable's
    examples pass them to ``get_interval_estimates``: IQM (:func:`iqm`), and
    ``rliable.metrics``' mean, median and optimality gap (NaN without a ``gamma``)."""
    from rliable import metrics

    def func(scores: np.ndarray) -> np.ndarray:
        gap = math.nan if gamma is None else metrics.aggregate_optimality_gap(scores, gamma)
        return np.array(
            [iqm(scores), metrics.aggregate_mean(scores), metrics.aggregate_median(scores), gap]
        )

    return func


def _did_you_mean(key: str, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _reached(trial: Trial, target: float, lower: bool) -> tuple[float, float] | None:
    for timesteps, episodes, value in trial.curve:
        if (value <= target) if lower else (value >= target):
            return timesteps, episodes
    return None


def _spread(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "q25": None, "q75": None, "min": None, "max": None}
    arr = np.asarray(values, dtype=float)
    q25, median, q75 = np.percentile(arr, [25, 50, 75])
    return {
        "median": float(median),
        "q25": float(q25),
        "q75": float(q75),
        "min": float(arr.min()),
        "max": float(arr.max()),
    }


def _curve(group: list[Trial], reps: int) -> dict[str, Any] | None:
    """IQM across the group's runs of their evaluations against timesteps, with its
    interval. A run that stopped early (it reached its target) keeps its last value."""
    library = _library()

    if not group or not all(t.curve for t in group):
        return None
    longest = max(group, key=lambda t: len(t.curve))
    start = max(t.curve[0][0] for t in group)
    xs = [p[0] for p in longest.curve if p[0] >= start]
    if len(xs) > CURVE_POINTS:  # evenly spaced evaluations, the last one kept
        xs = [xs[round(k)] for k in np.linspace(0, len(xs) - 1, CURVE_POINTS)]
    if not xs or not all(math.isfinite(x) for x in xs):
        return None
    rows = []
    for trial in group:
        ts = np.array([p[0] for p in trial.curve])
        vs = np.array([p[2] for p in trial.curve])
        at = np.searchsorted(ts, xs, side="right") - 1  # last evaluation at or before x
        rows.append(vs[np.clip(at, 0, len(vs) - 1)])
    scores = np.array(rows)[:, None, :]  # runs x 1 task x points

    # rliable's sample-efficiency recipe: the IQM at each point, per resample
    point, interval = library.get_interval_estimates(
        {"curve": scores}, _iqm_columns, reps=reps, confidence_interval_size=CONFIDENCE
    )
    return {
        "timesteps": [float(x) for x in xs],
        "iqm": point["curve"].tolist(),
        "low": interval["curve"][0].tolist(),
        "high": interval["curve"][1].tolist(),
    }


@dataclass
class Comparison:
    """The result of :func:`compare`: per group aggregates with intervals, pairwise
    probabilities of improvement, steps to the target, learning curves."""

    kind: str
    score: str
    lower_is_better: bool
    target: float | None
    reps: int
    seed: int
    groups: dict[str, dict[str, Any]]
    improvement: list[dict[str, Any]]
    curves: dict[str, dict[str, Any] | None]
    scores: dict[str, list[list[float]]]  # per group its (runs x tasks) matrix
    seconds: float = 0.0
    which: str = "final"  # each run scored by its final or its best evaluation
    poi_reps: int = POI_REPS  # resamples of the probability of improvement's intervals
    curve_reps: int = CURVE_REPS  # of the learning curves' band
    # performance profiles: thresholds, per group the fraction of runs above each and its band
    profiles: dict[str, Any] | None = None
    # {"method", "ranges": {env: {"low", "high", "from"}}} when scores are normalised per env
    normalization: dict[str, Any] | None = None
    split_by_env: bool = False  # env added to the grouping keys (the trials span envs)
    found: dict[str, int] = field(default_factory=dict)  # per group trials found (scored or not)
    left_out: list[dict[str, Any]] = field(default_factory=list)  # LeftOut.to_dict() of each
    unscored_dirs: list[str] = field(default_factory=list)  # given directories with no trial

    def what(self) -> str:
        """What the numbers are: ``RMSE x``, ``final evaluation return`` (normalised or not)."""
        if self.kind == "estimator":
            first = next(iter(self.groups.values()), {})
            what = f"RMSE {first.get('component', '')}".strip()
        else:
            what = f"{self.which} evaluation {self.score}"
        if self.normalization is not None:
            what += f", {self.normalization['method']} normalised per env"
        return what

    def to_dict(self) -> dict[str, Any]:
        return _jsonable(
            {
                "kind": self.kind,
                "score": self.score,
                "which": self.which,
                "lower_is_better": self.lower_is_better,
                "normalization": self.normalization,
                "split_by_env": self.split_by_env,
                "target": self.target,
                "confidence": CONFIDENCE,
                "reps": self.reps,
                "poi_reps": self.poi_reps,
                "curve_reps": self.curve_reps,
                "profile_reps": min(self.reps, PROFILE_REPS),
                "seed": self.seed,
                "seconds": self.seconds,
                "groups": self.groups,
                "found": self.found,
                "left_out": self.left_out,
                "unscored_dirs": self.unscored_dirs,
                "probability_of_improvement": self.improvement,
                "curves": self.curves,
                "profiles": self.profiles,
                "scores": self.scores,
            }
        )

    def csv_rows(self) -> list[dict[str, Any]]:
        """``compare.csv``: one row a group."""
        rows = []
        for name, g in self.groups.items():
            row: dict[str, Any] = {"group": name, "runs": g["runs"], "tasks": len(g["tasks"])}
            for agg in AGGREGATES:
                row[agg] = g[agg]
                row[f"{agg}_low"], row[f"{agg}_high"] = g[f"{agg}_ci"]
            reach = g.get("to_target")
            if reach is not None:
                row["reached"] = reach["reached"]
                for what in ("timesteps", "episodes"):
                    for stat in ("median", "q25", "q75"):
                        row[f"{what}_to_target_{stat}"] = reach[what][stat]
            rows.append(row)
        rows += [{"group": name, "runs": 0} for name in self._unscored_groups()]
        method = (self.normalization or {}).get("method", "")
        for row in rows:
            row["found"] = self.found.get(row["group"], row["runs"])
            row["normalization"] = method
        return rows

    def _unscored_groups(self) -> list[str]:
        """Groups whose every trial was left out."""
        return sorted(name for name in self.found if name not in self.groups)

    def table(self) -> str:
        """The terminal table: aggregates with intervals, steps to target, P(X > Y)."""
        lines = [
            f"{self.what()}; {100 * CONFIDENCE:.0f} % stratified bootstrap intervals "
            f"(rliable, {self.reps} resamples, seed {self.seed})"
            + ("" if self.target is None else f"; target {self.target:g}")
        ]
        if self.normalization is not None:
            spans = ", ".join(
                f"{env.split('/')[-1]} {_fmt(r['low'])} to {_fmt(r['high'])}"
                + (" (given)" if r["from"] == "given" else "")
                for env, r in self.normalization["ranges"].items()
            )
            lines.append(
                "each env's scores mapped by (x - low) / (high - low), low and high its "
                f"runs' lowest and highest unless given: {spans}"
            )
        show_found = any(self.found.get(n, g["runs"]) != g["runs"] for n, g in self.groups.items())
        show_found = show_found or bool(self._unscored_groups())
        heads = ["group", "runs", *(["found"] if show_found else [])]
        heads += [AGGREGATE_TITLES[a] for a in AGGREGATES]
        show_reach = self.kind == "run" and self.target is not None
        if show_reach:
            heads += ["reached", "timesteps to target (median [q25, q75])"]
        table = []
        for name, g in self.groups.items():
            row = [name, str(g["runs"])]
            if show_found:
                row.append(str(self.found.get(name, g["runs"])))
            for agg in AGGREGATES:
                value, (low, high) = g[agg], g[f"{agg}_ci"]
                row.append("-" if _nan(value) else f"{_fmt(value)} [{_fmt(low)}, {_fmt(high)}]")
            if show_reach:
                reach = g["to_target"]
                row.append(f"{reach['reached']}/{g['runs']}")
                ts = reach["timesteps"]
                row.append(
                    "-"
                    if ts["median"] is None
                    else f"{_fmt(ts['median'])} [{_fmt(ts['q25'])}, {_fmt(ts['q75'])}]"
                )
            table.append(row)
        for name in self._unscored_groups():
            table.append([name, "0", str(self.found[name]), *["-"] * (len(heads) - 3)])
        lines += ["", *_columns(heads, table)]
        if self.kind == "run" and self.target is None:
            lines.append("(no target: give --target for the optimality gap and steps to target)")
        if self.split_by_env:
            lines.append(
                "(grouped by env too: scores of different envs are not on one scale; "
                "--normalize min-max pools envs as rliable's tasks)"
            )
        if self.left_out:
            unknown = sum(1 for item in self.left_out if item["group"] is None)
            lines.append(
                f"({len(self.left_out)} trial{'s' * (len(self.left_out) != 1)} left out, "
                "each with its reason in compare.json"
                + (f"; {unknown} of them in no group (settings unreadable)" if unknown else "")
                + ")"
            )
        if self.improvement:
            sign = "<" if self.lower_is_better else ">"
            lines += [
                "",
                f"probability of improvement P(X {sign} Y) [95 % interval, "
                f"{self.poi_reps} resamples]",
            ]
            rows = [
                [p["x"], p["y"], f"{p['probability']:.2f} [{p['low']:.2f}, {p['high']:.2f}]"]
                for p in self.improvement
            ]
            lines += _columns(["X", "Y", "P"], rows)
        return "\n".join(lines)

    def write(self, outdir: str | Path) -> dict[str, Path]:
        """``compare.json`` and ``compare.csv`` into ``outdir``, each atomically (the plots:
        :func:`robolab.training.experiments.compare_plots.write`)."""
        out = Path(outdir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {"json": out / "compare.json", "csv": out / "compare.csv"}
        atomic_write_text(paths["json"], json.dumps(self.to_dict(), indent=1) + "\n")
        atomic_write_text(paths["csv"], _csv_text(self.csv_rows()))
        return paths


def check_plots(plots: Sequence[str]) -> None:
    """Refuse a plot name that is not one of :data:`PLOTS`."""
    unknown = [p for p in plots if p not in PLOTS]
    if unknown:
        raise ValueError(
            f"unknown plot {unknown[0]!r}{_did_you_mean(unknown[0], PLOTS)}; the plots are "
            f"{', '.join(PLOTS)}"
        )


def _profiles(score_dict: dict[str, np.ndarray], lower: bool, reps: int) -> dict[str, Any]:
    """Performance profiles with their band: rliable's ``create_performance_profile``, on 61
    thresholds across every score (its score distribution: the fraction of runs above tau,
    at or below it for RMSE), vectorised over tau (``np.vectorize`` costs a call per tau per
    resample)."""
    library = _library()

    everything = np.concatenate([s.ravel() for s in score_dict.values()])
    low, high = float(everything.min()), float(everything.max())
    if high <= low:
        low, high = low - 1.0, high + 1.0
    taus = np.linspace(low, high, 61)

    def profile(scores: np.ndarray, tau_list: np.ndarray) -> np.ndarray:
        flat = scores.ravel()[:, None]
        return (flat <= tau_list if lower else flat > tau_list).mean(axis=0)

    fractions, cis = library.create_performance_profile(
        score_dict, taus, custom_profile_func=profile, reps=reps
    )
    return {
        "taus": taus.tolist(),
        "groups": {
            name: {
                "fraction": np.asarray(fractions[name]).tolist(),
                "low": np.asarray(cis[name][0]).tolist(),
                "high": np.asarray(cis[name][1]).tolist(),
            }
            for name in score_dict
        },
    }


def _default_target(trials: list[Trial], score: str) -> float | None:
    """The runs' own ``target_return`` when they agree on one (for returns); 1 for coverage
    and success; else None (no optimality gap, no steps to target)."""
    if score in ("coverage", "success"):
        return 1.0
    targets = {t.settings.get("target_return") for t in trials}
    if len(targets) == 1:
        (only,) = targets
        if isinstance(only, (int, float)) and math.isfinite(only):
            return float(only)
    return None


def compare(
    paths: Sequence[str | Path],
    *,
    by: Sequence[str] = (),
    score: str = "return",
    which: str = "final",
    target: float | None = None,
    component: str | None = None,
    reps: int = REPS,
    seed: int = 0,
    curves: bool = True,
    poi_reps: int | None = None,
    profiles: bool = True,
    ready: Callable[[str, Comparison], None] | None = None,
    skip_bad: bool = False,
    normalize: str | None = None,
    ranges: dict[str, tuple[float, float]] | None = None,
    progress: Callable[[str], None] | None = None,
) -> Comparison:
    """Compare the trials under ``paths`` (see the module docstring).

    ``target`` is the optimality gap's ``gamma`` and the level for steps to target (default:
    the runs' ``target_return``, or 1 for coverage and success; none on normalised scores,
    where a given target is on the normalised scale); ``reps`` bootstrap
    resamples per aggregate interval, ``poi_reps`` per probability of improvement (default
    ``min(reps, POI_REPS)``), each at most what this machine's memory holds
    (:func:`bootstrap_bytes`), the learning curves' band at most :data:`CURVE_REPS`;
    ``seed`` makes the intervals reproducible (one seeding of NumPy's global generator, then
    the aggregates and the probabilities of improvement in that order, as rliable's
    functions called one after another would draw; the performance profiles and the
    learning curves seed it again for themselves); ``curves=False`` leaves the learning curves out,
    ``profiles=False`` the performance profiles.

    A trial that cannot be scored is an error (:class:`robolab.training.experiments.compare_inputs.Unscorable`)
    unless ``skip_bad``, which leaves it out: :attr:`Comparison.left_out` lists each with its
    reason, and each group says how many trials it found. ``normalize`` (one of
    :data:`NORMALIZATIONS`) pools envs as rliable's tasks on scores normalised per env,
    ``ranges`` giving an env's ``(low, high)`` (:mod:`robolab.training.experiments.compare_groups`); without it a
    group never mixes envs.

    ``ready(name, comparison)`` is called with the comparison so far as soon as the numbers
    of plot ``name`` are in it (``"profiles"``, ``"curves"``, then ``"aggregates"``), so that a
    :class:`robolab.training.experiments.compare_plots.Drawer` can draw it while the rest is computed.
    ``progress(message)`` hears how far a long bootstrap is (every :data:`PROGRESS_SECONDS`).
    """
    started = time.perf_counter()
    _check_reps(reps, poi_reps, {})  # the resamples' own arrays, before reading anything
    seed = int(check_number("seed", seed, 0, 2**32 - 1, integer=True))
    if target is not None:
        target = check_number("target", target)
    if ranges and normalize is None:
        raise ValueError("normalisation ranges need normalize='min-max' (--normalize min-max)")
    found = collect(paths, score=score, which=which, component=component, skip_bad=skip_bad)
    trials, left = found.trials, list(found.left_out)
    kind = trials[0].kind
    lower = kind == "estimator"
    normalization = None
    if normalize is not None:
        trials, normalization = grouping.normalize(trials, normalize, ranges)
    if target is None and kind == "run" and normalize is None:
        target = _default_target(trials, score)
    gamma = None if lower else target
    groups, found_in, split = grouping.group(trials, left, by, normalize is not None)
    if normalize is not None:
        groups, beyond = grouping.equal_runs(groups, skip_bad)
        left += beyond
    matrices = {name: grouping.matrix(group) for name, group in groups.items()}
    score_dict = {name: m for name, (m, _) in matrices.items()}
    reps, poi_reps = _check_reps(reps, poi_reps, matrices)
    curve_reps = min(reps, CURVE_REPS)
    library = _library()
    result = Comparison(
        kind=kind,
        score="rmse" if lower else score,
        lower_is_better=lower,
        target=target,
        reps=reps,
        seed=seed,
        groups={},
        improvement=[],
        curves={name: None for name in groups},
        scores={name: m.tolist() for name, m in score_dict.items()},
        which=which,
        poi_reps=poi_reps,
        curve_reps=curve_reps,
        normalization=normalization,
        split_by_env=split,
        found=found_in,
        left_out=[item.to_dict() for item in left],
        unscored_dirs=[str(p) for p in found.empty],
    )
    tell = ready or (lambda name, comparison: None)
    # the plots' own numbers first, so that they are drawn while the rest is computed; each
    # seeds the generator for itself, so the aggregates' and P(X > Y)'s draws are rliable's
    if profiles:
        with global_seed(seed):
            result.profiles = _profiles(score_dict, lower, min(reps, PROFILE_REPS))
        tell("profiles", result)
    if curves and not lower:
        with global_seed(seed):
            result.curves = {name: _curve(group, curve_reps) for name, group in groups.items()}
        tell("curves", result)
    with global_seed(seed):
        func = _reporting(
            aggregate_func(gamma), len(score_dict) * (reps + 2), "the aggregates", progress
        )
        points, intervals = library.get_interval_estimates(
            score_dict, func, reps=reps, confidence_interval_size=CONFIDENCE
        )
        results: dict[str, dict[str, Any]] = {}
        for name, group in groups.items():
            m, tasks = matrices[name]
            g: dict[str, Any] = {"runs": len(group), "found": found_in[name], "tasks": tasks}
            for i, agg in enumerate(AGGREGATES):
                g[agg] = float(points[name][i])
                g[f"{agg}_ci"] = [float(intervals[name][0, i]), float(intervals[name][1, i])]
            if lower:
                g["component"] = group[0].settings.get("component")
            elif target is not None:
                reached = [r for r in (_reached(t, target, lower) for t in group) if r is not None]
                g["to_target"] = {
                    "target": target,
                    "reached": len(reached),
                    "fraction": len(reached) / len(group),
                    "timesteps": _spread([r[0] for r in reached]),
                    "episodes": _spread([r[1] for r in reached]),
                }
            g["trials"] = [
                {"path": str(t.path), "task": t.task, "score": t.score}
                | ({} if t.raw_score is None else {"raw_score": t.raw_score})
                for t in group
            ]
            results[name] = g
        result.groups = results
        tell("aggregates", result)
        pairs = _pairs(matrices)
        improvement = []
        if pairs:
            sign = -1.0 if lower else 1.0  # lower RMSE is the improvement
            pair_dict = {f"{x}|{y}": [sign * a, sign * b] for (x, y), (a, b) in pairs.items()}
            total = len(pairs) * (poi_reps + 2)
            p_points, p_intervals = library.get_interval_estimates(
                pair_dict,
                _reporting(probability_of_improvement, total, "P(X > Y)", progress),
                reps=poi_reps,
                confidence_interval_size=CONFIDENCE,
            )
            for (x, y), key in zip(pairs, pair_dict, strict=True):
                improvement.append(
                    {
                        "x": x,
                        "y": y,
                        "probability": float(p_points[key]),
                        "low": float(np.ravel(p_intervals[key])[0]),
                        "high": float(np.ravel(p_intervals[key])[1]),
                    }
                )
        result.improvement = improvement
    result.seconds = round(time.perf_counter() - started, 3)
    return result


def _pairs(
    matrices: dict[str, tuple[np.ndarray, list[str]]],
) -> dict[tuple[str, str], list[np.ndarray]]:
    """The pairs of groups with the same tasks, each with its two score matrices."""
    names = list(matrices)
    return {
        (x, y): [matrices[x][0], matrices[y][0]]
        for i, x in enumerate(names)
        for y in names[i + 1 :]
        if matrices[x][1] == matrices[y][1]
    }


def bootstrap_bytes(reps: int, statistics: int) -> int:
    """Bytes that rliable's ``get_interval_estimates`` holds for ``reps`` resamples of a
    function of ``statistics`` numbers: arch's ``_construct_bootstrap_estimates`` keeps a
    ``(reps, statistics)`` float64 array of results and one as large for studentized results,
    and the percentile interval copies one column (tracemalloc's peak: 72 bytes a resample for
    the four aggregates, 24 for P(X > Y)). The resamples themselves (runs x tasks) are drawn
    one at a time."""
    return 8 * reps * (2 * statistics + 1)


def _check_reps(
    reps: Any, poi_reps: Any, matrices: dict[str, tuple[np.ndarray, list[str]]]
) -> tuple[int, int]:
    """``reps`` and ``poi_reps`` (default ``min(reps, POI_REPS)``) within what this machine's
    memory holds: :func:`bootstrap_bytes`, plus per resample a few copies of the largest
    group's scores (the draw, the IQM's sort) and, for P(X > Y), two booleans per pair of
    runs (its ``x > y`` and ``x == y``) of the groups' ``matrices``."""
    largest = max((m.size for m, _ in matrices.values()), default=0)
    reps = check_in_memory(
        "reps",
        reps,
        100,
        bootstrap_bytes(1, len(AGGREGATES)),
        fixed=4 * 8 * largest,
        what="rliable's bootstrap arrays",
        per="a resample",
    )
    poi_reps = min(reps, POI_REPS) if poi_reps is None else poi_reps
    pair_bytes = [
        2 * a.shape[0] * b.shape[0] * a.shape[1] + 4 * 8 * (a.size + b.size)
        for a, b in _pairs(matrices).values()
    ]
    poi_reps = check_in_memory(
        "poi_reps",
        poi_reps,
        100,
        bootstrap_bytes(1, 1),
        fixed=max(pair_bytes, default=0),
        what="rliable's bootstrap arrays of P(X > Y)",
        per="a resample",
    )
    return reps, poi_reps


# Seconds between two reports of a long bootstrap's progress.
PROGRESS_SECONDS = 5.0


def _reporting(
    func: Callable[..., Any], total: int, what: str, progress: Callable[[str], None] | None
) -> Callable[..., Any]:
    """``func``, telling ``progress`` how many of ``total`` calls are done every
    :data:`PROGRESS_SECONDS` (rliable calls it once a resample)."""
    if progress is None:
        return func
    done, start = 0, time.monotonic()
    last = start

    def counted(*args: Any) -> Any:
        nonlocal done, last
        done += 1
        now = time.monotonic()
        if now - last >= PROGRESS_SECONDS:
            last = now
            left = (now - start) / done * (total - done)
            progress(
                f"bootstrap of {what}: {done} of {total} resamples ({100 * done // total} %, "
                f"about {left:.0f} s left)"
            )
        return func(*args)

    return counted


# -- formatting ------------------------------------------------------------------------------
def _nan(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _fmt(value: float) -> str:
    """Three significant digits (benchmarks/sweep.py --only stability measures how much an
    interval's ends move between bootstrap seeds at :data:`REPS` resamples)."""
    if _nan(value):
        return "-"
    if abs(value) >= 1000:
        return f"{value:.0f}"
    return f"{value:.3g}"


def _columns(heads: list[str], rows: list[list[str]]) -> list[str]:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(heads)]

    def line(cells: list[str]) -> str:
        return "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        ).rstrip()

    return [line(heads), line(["-" * w for w in widths]), *(line(r) for r in rows)]


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


def _csv_text(rows: list[dict[str, Any]]) -> str:
    columns: list[str] = []
    for row in rows:
        columns += [c for c in row if c not in columns]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if _nan(v) else v for k, v in row.items()})
    return buffer.getvalue()
