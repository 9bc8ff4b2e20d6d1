"""What ``make results`` writes: the tables of each results page and the README's headline.

Each :class:`~_tables.Table` names the lines it takes (``where``), the fields that name a row
(``key``) and its columns, each a JSON field of those lines (or a function of the line) and how
it is written. The words of a row label come from the measurement's own fields; what a figure
means is said in ``docs/results.md``, around the tables.

Adding a benchmark's tables:

1. The script records each measurement with ``record("<script>", measurement="<kind>", ...)``
   from ``_record.py`` and gives its parser ``add_arguments`` (``--no-record``).
2. Here, a :class:`~_tables.Page` named after the script with a table per kind of line, and
   the page in :data:`PAGES`::

       TRAIN_OVERHEAD = Page(
           "train_overhead",
           (
               Table(
                   "steps",
                   where={"measurement": "overhead"},
                   key=("env", "algo"),
                   columns=(
                       Column("env", "env", code),
                       Column("algorithm", "algo"),
                       Column("overhead a step", "overhead_us", num(1, " us"), history=True),
                   ),
               ),
           ),
       )

   ``history=True`` puts beside a figure the one it replaced (measured on another commit).
3. A section of ``docs/results.md`` whose heading names ``benchmarks/<script>.py`` and includes
   ``_results/<script>.md`` (whole, or one table between ``<!-- table NAME -->`` and
   ``<!-- /table NAME -->``), with the prose that says what the figures mean.
4. ``make results`` writes ``docs/_results/<script>.md``: a table whose lines are not in the
   results yet says so, with the command that measures it (``Table.command``, or the script
   with its defaults). ``tests/test_results.py`` fails while a results file has no page or a
   page differs from what its results give.

A row of the README's headline is a :class:`~_tables.Headline` in :data:`HEADLINE`: what it
shows, the results file and a function from that file's runs to the figure.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from _tables import (
    Column,
    Headline,
    Page,
    Run,
    Table,
    as_written,
    code,
    get,
    met,
    newest,
    num,
    percent,
    sig,
    spread,
    text,
    times,
)


def _rank(known: Sequence[Any] | Mapping[Any, Any], value: Any) -> int:
    """Where ``value`` stands in ``known`` (a row order); what is not there comes last."""
    known = list(known)
    return known.index(value) if value in known else len(known)


def _label(names: Mapping[str, str], field: str) -> Any:
    """A column of a label chosen by the value of ``field`` (the value itself if unnamed)."""
    return lambda line: names.get(get(line, field), get(line, field))


# --- env_step --------------------------------------------------------------------------------

ENV_STEP = Page(
    "env_step",
    (
        Table(
            "rates",
            where={
                "measurement": ("make", "unwrapped", "bare_physics", "peer", "peer_bare_physics")
            },
            key=("measurement",),
            columns=(
                Column("what", "what", code),
                Column("steps/s", "steps_per_second", num(), history=True),
                Column("us/step", "microseconds_per_step", num(2), history=True),
            ),
        ),
        Table(
            "ratios",
            where={
                "measurement": (
                    "overhead_above_bare_physics",
                    "unwrapped_cost_over_bare_physics",
                    "make_speed_over_InvertedPendulum-v5",
                )
            },
            key=("measurement", "env"),
            columns=(
                Column(
                    "what",
                    lambda line: {
                        "unwrapped_cost_over_bare_physics": "unwrapped robolab/CartPole-v0 "
                        "over its bare physics, time a step",
                        "make_speed_over_InvertedPendulum-v5": 'gymnasium.make("robolab/'
                        'CartPole-v0") over gymnasium.make("InvertedPendulum-v5"), steps/s',
                    }.get(line["measurement"], f"{line.get('env')}: us a step above its physics"),
                ),
                Column(
                    "value",
                    lambda line: line.get("value", line.get("microseconds_per_step")),
                    sig,
                    history=True,
                ),
                Column("target", "target"),
                Column("met", "met", met),
            ),
        ),
    ),
)


# --- render ----------------------------------------------------------------------------------

RENDER_CASES = {
    "inverted_pendulum": "`InvertedPendulum-v5`",
    "cartpole": "`robolab/CartPole-v0`",
    "cartpole_old": "`robolab/CartPole-v0`, the old models",
    "cleaner_top": "`robolab/Cleaner-v0`, top camera",
    "cleaner_top_old": "`robolab/Cleaner-v0`, top camera, the old models",
    "cli_render": "`robolab render` end to end (LQR, overlays, H.264)",
}


def _over_old_models(line: Mapping[str, Any], run: Sequence[Mapping[str, Any]]) -> Any:
    """The old models' CPU time a frame over this case's, measured in the same run."""
    old = [o for o in run if o.get("case") == f"{line.get('case')}_old"]
    if not old or not old[0].get("cpu_ms_per_frame") or not line.get("cpu_ms_per_frame"):
        return None
    return old[0]["cpu_ms_per_frame"] / line["cpu_ms_per_frame"]


RENDER = Page(
    "render",
    (
        Table(
            "frames",
            where={"case": tuple(RENDER_CASES)},
            key=("case",),
            order=lambda line: list(RENDER_CASES).index(line["case"]),
            columns=(
                Column("case", _label(RENDER_CASES, "case")),
                Column("frames/s", "frames_per_s", num(2), history=True),
                Column("CPU ms a frame", "cpu_ms_per_frame", num(1), history=True),
                Column("frames/s over InvertedPendulum-v5", "ratio_to_inverted_pendulum", times()),
                Column(
                    "CPU a frame: the old models over these",
                    _over_old_models,
                    times(),
                    history=True,
                    with_run=True,
                ),
            ),
        ),
    ),
)


# --- deep ------------------------------------------------------------------------------------


def _count(value: Any) -> Any:
    return len(value) if isinstance(value, list) else value


def _target(line: Mapping[str, Any]) -> str:
    return (
        f"{str(line['algo']).upper()}, `{str(line['env']).removeprefix('robolab/')}`, "
        f">= {line['bar']:g} within {line['budget_timesteps']:,} timesteps"
    )


def _of_seeds(line: Mapping[str, Any]) -> str:
    return f"{line.get('seeds_meeting_bar', '?')} of {_count(line.get('seeds'))}"


def _deep_notes(line: Mapping[str, Any]) -> str:
    notes = []
    if line.get("run_best_eval_return") is not None:
        notes.append(f"best evaluation {sig(line['run_best_eval_return'])}")
    if line.get("final_eval_return") is not None:
        notes.append(f"last evaluation {sig(line['final_eval_return'])}")
    if line.get("final_model_returns_without_normalize"):
        notes.append(
            "the final model without normalisation: "
            + text(line["final_model_returns_without_normalize"])
        )
    if line.get("normalize"):
        notes.append("`normalize: true`")
    if line.get("train_minutes") is not None:
        notes.append(f"{sig(line['train_minutes'])} min of training")
    return "; ".join(notes) or "-"


DEEP = Page(
    "deep",
    (
        Table(
            "targets",
            where={"measurement": "target"},
            key=("env", "algo", "bar", "budget_timesteps"),
            columns=(
                Column("target", _target),
                Column("seeds reaching it", _of_seeds, history=True),
                Column(
                    "robolab evaluate: mean return, median (min to max)",
                    "evaluate_mean_return",
                    spread(1),
                    history=True,
                ),
                Column(
                    "timesteps to the bar, median (min to max)",
                    "run_eval_reached_bar_at",
                    spread(),
                    history=True,
                ),
                Column("wall seconds to the bar", "seconds_to_bar", spread(1)),
                Column("met", "met", met),
                Column("notes", _deep_notes),
            ),
        ),
        Table(
            "seeds",
            title="Each seed",
            where={"measurement": "seed"},
            key=("env", "algo", "seed", "budget_timesteps"),
            columns=(
                Column("algorithm, env", lambda line: f"{line['algo'].upper()}, `{line['env']}`"),
                Column("seed", "seed"),
                Column("robolab evaluate: mean return", "evaluate_mean_return", num(1)),
                Column("its std", "evaluate_std_return", num(1)),
                Column("timesteps to the bar", "run_eval_reached_bar_at", num()),
                Column("best evaluation of the run", "run_best_eval_return", num(1)),
                Column("train + evaluate, wall s", "train_seconds", num(1)),
            ),
        ),
        Table(
            "cleaner",
            title="PPO on the cleaner",
            where={"measurement": "cleaner"},
            key=("algo",),
            columns=(
                Column(
                    "run",
                    lambda line: (
                        f"{line['algo'].upper()}, `Cleaner-v0` on seed-room-a, "
                        f"{line['timesteps']:,} timesteps"
                    ),
                ),
                Column(
                    "training",
                    lambda line: (
                        f"{sig(line['train_minutes'])} min"
                        if "train_minutes" in line
                        else f"{num(1)(line.get('train_seconds'))} s"
                    ),
                ),
                Column("mean coverage", "mean_coverage", num(2), history=True),
                Column("episodes finished", "success_rate", percent(0)),
                Column("time / boustrophedon", "time_over_boustrophedon", times()),
                Column("target met", "met", met),
            ),
        ),
    ),
)


# --- cleaner ---------------------------------------------------------------------------------


def _cpu_a_step(prefix: str = "") -> Any:
    """CPU time of a control step (us) or of a tile move (ms), whichever the line has."""

    def value(line: Mapping[str, Any]) -> str:
        if line.get(f"{prefix}cpu_us_per_step") is not None:
            return as_written(" us a step")(line[f"{prefix}cpu_us_per_step"])
        if line.get(f"{prefix}cpu_us_per_move") is not None:
            return f"{num(1)(line[f'{prefix}cpu_us_per_move'] / 1000)} ms a move"
        if line.get(f"{prefix}cpu_ms_per_move") is not None:
            return as_written(" ms a move")(line[f"{prefix}cpu_ms_per_move"])
        return "-"

    return value


POLICY_NAMES = {
    "exact": "exact-walk follower",
    "boustrophedon": "boustrophedon follower",
    "bounce": "random bounce",
}

CLEANER = Page(
    "cleaner",
    (
        Table(
            "side-by-side",
            title="Speed against an older commit, side by side",
            where={"measurement": "cleaner_side_by_side"},
            key=("env",),
            columns=(
                Column("env, random actions", "env", code),
                Column("CPU", _cpu_a_step(), history=True),
                Column("older commit", "baseline", code),
                Column("its CPU", _cpu_a_step("baseline_")),
                Column("speedup", "speedup", times(2), history=True),
            ),
        ),
        Table(
            "rates",
            title="Steps per second",
            where={"measurement": ("cleaner_steps", "gridroom_steps")},
            key=("env", "observation"),
            columns=(
                Column(
                    "env, random actions",
                    lambda line: (
                        f"`{line['env']}`"
                        + (
                            f", {line['observation']} observation"
                            if line.get("observation")
                            else ""
                        )
                    ),
                ),
                Column("steps/s", "steps_per_second", num(), history=True),
                Column("CPU us a step", "cpu_us_per_step", num(1), history=True),
                Column("simulated s per wall s", "simulated_seconds_per_wall_second", num()),
                Column("bare physics, steps/s", "bare_physics_steps_per_second", num()),
            ),
        ),
        Table(
            "optima",
            title="The exact optimum of each room",
            where={"measurement": "planner"},
            key=("layout",),
            columns=(
                Column(
                    "layout",
                    lambda line: (
                        line["layout"]
                        + (" (push tiles as floor)" if line.get("push_tiles_removed") else "")
                    ),
                ),
                Column("free tiles", "free_tiles", num()),
                Column("exact optimum, moves", "optimum_moves", num(), history=True),
                Column("proven", "proven_optimal"),
                Column("solve time", "exact_seconds", as_written(" s")),
                Column("boustrophedon, moves", "boustrophedon_moves", num()),
                Column("boustrophedon / optimum", "boustrophedon_over_optimum", times()),
            ),
        ),
        Table(
            "baselines",
            title="The baselines in MuJoCo",
            where={"measurement": "baseline"},
            key=("layout", "policy"),
            columns=(
                Column("layout", "layout"),
                Column("policy", _label(POLICY_NAMES, "policy")),
                Column("coverage", "coverage", num(3)),
                Column("reached 95 %", "reached_goal"),
                Column("simulated time", "simulated_seconds", as_written(" s"), history=True),
                Column("time / exact walk", "time_over_exact", times()),
                Column(
                    "time / the 5 ms physics (`a1c5be7`)",
                    # also under the name the lines of commit bb5c02a give it
                    lambda line: line.get(
                        "time_over_5ms_physics", line.get("time_over_before_issue_11")
                    ),
                    times(3),
                ),
                Column("collisions", "collisions", num()),
            ),
        ),
    ),
)


# --- tabular (and tabular_coverage) -------------------------------------------------------------


def _named(values: Any, digits: int = 2) -> str:
    """``{"greedy": 0.99, ...}`` as ``greedy 0.99, ...``."""
    if not isinstance(values, Mapping):
        return "-"
    return ", ".join(f"{k} {num(digits)(v)}" for k, v in values.items())


TABULAR = Page(
    "tabular",
    (
        Table(
            "cartpole",
            title="Q-learning on the cart-pole",
            where={"measurement": "cartpole_q_learning"},
            key=("seed",),
            columns=(
                Column("seed", "seed"),
                Column(
                    "robolab evaluate RUN --episodes 100: mean return",
                    "greedy_mean_return_100",
                    num(1),
                    history=True,
                ),
                Column("best evaluation at episode", "best_eval_episode", num(), history=True),
                Column("train, wall s", "train_seconds", num(1)),
                Column("target", "target"),
                Column("met", "met", met),
            ),
        ),
        Table(
            "coverage",
            title="GridRoom coverage with the defaults (Dyna on the visited mask)",
            script="tabular_coverage",
            where={"measurement": "gridroom_coverage_run"},
            key=("layout", "seed"),
            columns=(
                Column("layout", "layout"),
                Column("seed", "seed"),
                Column("greedy walk, moves", "run_greedy_moves", num(), history=True),
                Column("optimum", "optimum_moves", num()),
                Column("ratio", "ratio", times()),
                Column("within 1.1x from episode", "within_target_at_episode", num()),
                Column("at the optimum from episode", "optimal_at_episode", num()),
                Column("train, CPU s", "train_cpu_seconds", num(1)),
                Column("met", "met", met),
            ),
        ),
        Table(
            "frontier",
            title="Plain Q-learning on the frontier observation",
            where={"measurement": ("gridroom_coverage", "gridroom_wind")},
            key=("measurement", "layout"),
            columns=(
                Column(
                    "layout",
                    lambda line: (
                        line["layout"]
                        + (
                            f", push tiles push with probability {line['push_prob']:g}"
                            if line.get("push_prob")
                            else ""
                        )
                    ),
                ),
                Column("episodes", "episodes", num()),
                Column(
                    "greedy walk, moves (mean over 100 episodes with push tiles)",
                    lambda line: line.get("learned_greedy_moves", line.get("mean_moves")),
                    sig,
                    history=True,
                ),
                Column(
                    "optimum (without push tiles)",
                    lambda line: line.get("optimum_moves", line.get("calm_optimum_moves")),
                    num(),
                ),
                Column("ratio", "ratio", times(), history=True),
                Column("target", "target"),
                Column("met", "met", met),
            ),
        ),
        Table(
            "bandits",
            title="The 10-armed testbed",
            where={"measurement": "bandit_testbed"},
            key=("measurement",),
            columns=(
                Column(
                    "runs x plays",
                    lambda line: f"{line.get('runs', 0):,} x {line.get('plays', 0):,}",
                ),
                Column("seconds", "seconds", num(2), history=True),
                Column("average reward at the last play", "final_average_reward", _named),
                Column("optimal action at the last play", "final_optimal_action", _named),
            ),
        ),
    ),
    extra_scripts=("tabular_coverage",),
)


# --- cleaner_maps ----------------------------------------------------------------------------

MAPS_VARIANTS = {
    "v0": "`Cleaner-v0`",
    "v1_maps_known": "`CleanerMaps-v0`, known obstacles",
    "v1_maps_seen": "`CleanerMaps-v0`, seen obstacles",
    "v1_flat": "`CleanerMaps-v0`, flat observation",
}


def _shape(value: Any) -> str:
    return "not recorded" if not value else " x ".join(str(v) for v in value)


CLEANER_MAPS = Page(
    "cleaner_maps",
    (
        Table(
            "steps",
            title="An env step",
            where={"measurement": "env_steps"},
            key=("variant",),
            order=lambda line: list(MAPS_VARIANTS).index(line["variant"]),
            columns=(
                Column("variant", _label(MAPS_VARIANTS, "variant")),
                Column("steps/s", "steps_per_second", num()),
                Column("steps per CPU s", "steps_per_cpu_second", num()),
                Column("CPU a step / Cleaner-v0's", "cpu_over_v0", times(), history=True),
            ),
        ),
        Table(
            "maps",
            title="The maps",
            where={"measurement": "maps_call"},
            key=("measurement",),
            columns=(
                Column("maps", "shape", _shape),
                Column("one observation, CPU us", "observe_cpu_us", num(1), history=True),
                Column("marking a step's cleaned cells, CPU us", "add_cleaned_cpu_us", num(1)),
                Column("cleaned cells a step", "new_cells_per_step", num(2)),
            ),
        ),
        Table(
            "terms",
            title="Reward terms over an episode of seed-room-a",
            where={"measurement": "reward_terms"},
            key=("layout", "policy"),
            columns=(
                Column("policy", _label(POLICY_NAMES, "policy")),
                Column("steps", "steps", num()),
                Column("coverage", "coverage", num(3)),
                Column("clean", "sums.reward_clean", sig, history=True),
                Column("time", "sums.reward_time", sig),
                Column("collisions", "sums.reward_collision", sig),
                Column("complete", "sums.reward_complete", sig),
                Column("total variation", "sums.reward_tv", sig),
            ),
        ),
        Table(
            "update",
            title="A PPO-sized gradient step of the map encoder",
            where={"measurement": "update_cost"},
            key=("map_shape",),
            columns=(
                Column("maps", "map_shape", _shape),
                Column("CPU ms a gradient step", "cpu_ms_per_gradient_step", sig, history=True),
                Column(
                    "CPU s of updates per 1,000 env steps (10 epochs)",
                    "update_cpu_s_per_1000_env_steps",
                    sig,
                    history=True,
                ),
            ),
        ),
        Table(
            "ppo",
            title="PPO with MapsExtractor, one torch thread, 4 envs",
            where={"measurement": "ppo_speed"},
            key=("map_shape",),
            columns=(
                Column("maps", "map_shape", _shape),
                Column("timesteps", "timesteps", num()),
                Column("timesteps/s", "steps_per_second", num()),
                Column("timesteps per CPU s", "steps_per_cpu_second", num()),
            ),
        ),
    ),
)


# --- generate --------------------------------------------------------------------------------


def _range(field: str, unit: str = "") -> Any:
    """``{"min", "median", "max"}`` as ``min to max (median m)``."""

    def value(line: Mapping[str, Any]) -> str:
        v = get(line, field)
        if not isinstance(v, Mapping) or v.get("min") is None:
            return "-"
        out = f"{sig(v['min'])} to {sig(v['max'])}{unit}"
        return out + (f" (median {sig(v['median'])})" if v.get("median") is not None else "")

    return value


def _median_and_worst(field: str) -> Any:
    def value(line: Mapping[str, Any]) -> str:
        v = get(line, field)
        if not isinstance(v, Mapping) or v.get("median") is None:
            return "-"
        return f"{times()(v['median'])} (median), {times()(v['max'])} at worst"

    return value


def _ms(field: str) -> Any:
    return lambda line: "-" if get(line, field) is None else f"{sig(get(line, field))} ms"


GENERATE = Page(
    "generate",
    (
        Table(
            "rooms",
            title="The rooms drawn",
            where={"measurement": "distribution"},
            key=("measurement",),
            transpose=True,
            columns=(
                Column("rooms", "rooms", num()),
                Column("tiles a side", lambda line: _range("width")(line)),
                Column("free tiles", _range("free_tiles"), history=True),
                Column("with a corridor", "share_with_corridor", percent(0), history=True),
                Column("with no-entry tiles", "share_with_no_entry_tiles", percent(0)),
                Column("with push tiles", "share_with_push_tiles", percent(0)),
                Column(
                    "exact walks proven optimal",
                    lambda line: (
                        None
                        if line.get("exact_tried") is None
                        else f"{line.get('exact_proven_optimal')} of {line['exact_tried']}"
                    ),
                    history=True,
                ),
                Column("exact walks, moves", _range("exact_moves")),
                Column("moves a free tile (median)", "exact_moves_per_free_tile.median", sig),
                Column("boustrophedon / exact walk", _median_and_worst("boustrophedon_over_exact")),
            ),
        ),
        Table(
            "rate",
            title="Drawing rooms",
            where={"measurement": "rate"},
            key=("measurement",),
            columns=(
                Column("rooms", "rooms", num()),
                Column("rooms/s", "rooms_per_second", sig, history=True),
                Column("draws rejected", "draws_rejected_fraction", percent(1)),
                Column("of them matching a test room", "rejected_as_test_room", num()),
                Column("placements undone", "placements_undone_fraction", percent(1)),
            ),
        ),
        Table(
            "reset",
            title="A reset into a new generated room",
            where={"measurement": "reset"},
            key=("measurement",),
            transpose=True,
            columns=(
                Column("resets", "resets", num()),
                Column("a reset, CPU (median)", _ms("reset_cpu_ms.median"), history=True),
                Column("a reset, wall (median)", _ms("reset_wall_ms.median")),
                Column("drawing the room, CPU (median)", _ms("room_cpu_ms.median")),
                Column("building its model, CPU (median)", _ms("model_cpu_ms.median")),
                Column("a step, CPU us", "step_cpu_us", sig),
                Column("a reset / 3000 steps, CPU", "reset_over_3000_steps", percent(1)),
            ),
        ),
    ),
)


# --- team ------------------------------------------------------------------------------------


def _time_to_95(line: Mapping[str, Any]) -> str:
    """Mean simulated time to 95 % with its range over the episodes that reached it."""
    mean = line.get("mean_time_to_95_s")
    if mean is None:
        return "never"
    times_ = [t for t in line.get("time_to_95_s") or [] if t is not None]
    low_high = (min(times_), max(times_)) if len(times_) > 1 else line.get("time_to_95_range_s")
    text_ = f"{sig(mean)} s"
    if low_high and low_high[0] != low_high[1]:
        text_ += f" ({sig(low_high[0])} to {sig(low_high[1])})"
    return text_


def _reached(line: Mapping[str, Any]) -> str:
    if line.get("reached_95") is None:
        return "-"
    return f"{line['reached_95']} of {line.get('episodes', '?')}"


TEAM_POLICIES = {
    ("team_tiles", "zero_shot"): "the shipped policy on every robot, zero-shot",
    ("team_tiles", "learned"): "PPO from the shipped policy",
    ("team_learned", "learned"): "PPO on wheel speeds",
    ("team_learned", "follower"): "team follower",
    ("team_learned", "bounce"): "random-bounce robots",
    ("team_baseline", "follower"): "team follower",
    ("team_baseline", "bounce"): "random-bounce robots",
    ("single_cleaner", "pretrained:cleaner"): "the shipped cleaner alone",
}


def _team_who(line: Mapping[str, Any]) -> str:
    name = TEAM_POLICIES.get((line.get("benchmark"), line.get("policy")), line.get("policy"))
    if line.get("run_budget"):
        name += f", {line['run_budget']} timesteps"
    elif line.get("run_timesteps"):
        name += f", {line['run_timesteps']:,} timesteps"
    robots = line.get("robots", "?")
    where = f"{robots} robot{'' if robots == 1 else 's'}"
    return f"{name} ({where}, `{line['env']}`)" if line.get("env") else f"{name} ({where})"


def _walks(line: Mapping[str, Any]) -> str:
    return text(line.get("walk_moves"))


def _speedup(line: Mapping[str, Any]) -> str:
    if line.get("speedup") is None:
        return "-"
    return f"{num(2)(line['speedup'])} ({line.get('ideal_speedup', '?')})"


TEAM_EPISODES = ("team_tiles", "team_baseline", "single_cleaner")
TEAM = Page(
    "team",
    (
        Table(
            "follower",
            title="The team follower",
            where={"benchmark": "team_follower"},
            key=("layout", "robots"),
            columns=(
                Column("layout", "layout"),
                Column("robots", "robots"),
                Column("walk moves", _walks),
                Column("time to 95 %", "time_to_95_s", as_written(" s"), history=True),
                Column("speedup (ideal)", _speedup),
                Column("robot-robot collisions", "robot_collisions", num()),
                Column("all collisions", "collisions", num()),
            ),
        ),
        Table(
            "wheels",
            title="Parameter-shared PPO on wheel speeds",
            where={"benchmark": "team_learned"},
            key=("policy", "layout", "run_timesteps"),
            columns=(
                Column("team", _team_who),
                Column("layout", "layout"),
                Column("episodes", "episodes"),
                Column("coverage", "mean_coverage", num(3), history=True),
                Column("time to 95 %", _time_to_95),
                Column("robot-robot collisions", "robot_collisions", num()),
                Column("all collisions", "collisions", num()),
                Column("team return", "mean_team_return", sig),
            ),
        ),
        Table(
            "tiles",
            title="The single learned cleaner on every robot",
            where={"benchmark": TEAM_EPISODES},
            key=("benchmark", "policy", "layout", "run_budget"),
            order=lambda line: (
                TEAM_EPISODES.index(line["benchmark"]),
                line.get("run_budget") or "",
                line["layout"] != "seed-room-a",
            ),
            columns=(
                Column("team", _team_who),
                Column("layout", "layout"),
                Column("coverage", "mean_coverage", num(3), history=True),
                Column("time to 95 %: mean (range)", _time_to_95, history=True),
                Column("reached 95 %", _reached),
                Column("robot-robot collisions", "robot_collisions", num()),
                Column("all collisions", "collisions", num()),
            ),
        ),
        Table(
            "plan",
            title="The exact team plan",
            where={"bench": "team_plan"},
            key=("layout", "robots"),
            columns=(
                Column("layout", "layout"),
                Column("robots", "robots"),
                Column("makespan (moves)", "makespan", num(), history=True),
                Column("walks", _walks),
                Column("bound", "lower_bound", num(), history=True),
                Column(
                    "gap",
                    lambda line: (
                        "proven optimal" if line.get("optimal") else num(2)(line.get("gap"))
                    ),
                ),
                Column(
                    "solve time (CPU)",
                    lambda line: (
                        f"{num(1)(line.get('seconds'))} s ({num(1)(line.get('cpu_seconds'))} s)"
                    ),
                ),
                Column("method", "method"),
                Column("speedup over one robot (ideal k)", _speedup),
            ),
        ),
        Table(
            "q-learning",
            title="Independent Q-learning on the grid twin",
            where={"bench": "team_q_learning"},
            key=("layout", "robots", "seed"),
            columns=(
                Column("layout", "layout"),
                Column("robots", "robots"),
                Column("seed", "seed"),
                Column("episodes", "episodes", num()),
                Column("covers the room", "finished"),
                Column("makespan", "makespan", num(), history=True),
                Column("exact team plan", "plan_makespan", num()),
                Column("makespan / plan", "makespan_ratio", times()),
                Column("train, CPU s", "train_cpu_seconds", num(1)),
            ),
        ),
    ),
)


# --- sweep -----------------------------------------------------------------------------------

ALGO_NAMES = {"q-learning": "Q-learning", "sarsa": "SARSA"}


def _interval(field: str) -> Any:
    """``{"value", "low", "high"}`` as ``value [low, high]``."""

    def value(line: Mapping[str, Any]) -> str:
        v = get(line, field)
        if not isinstance(v, Mapping) or v.get("value") is None:
            return "-"
        return f"{sig(v['value'])} [{sig(v['low'])}, {sig(v['high'])}]"

    return value


def _quartiles(line: Mapping[str, Any]) -> str:
    v = line.get("timesteps_to_target")
    if not isinstance(v, Mapping) or v.get("median") is None:
        return "-"
    return f"{sig(v['median'])} [{sig(v['q25'])}, {sig(v['q75'])}]"


def _wall_per_trial(line: Mapping[str, Any]) -> str:
    v = line.get("wall_seconds_per_trial")
    if not isinstance(v, Mapping) or v.get("median") is None:
        return "-"
    out = f"{sig(v['median'])} s"
    return out + (f" ({sig(v['min'])} to {sig(v['max'])})" if v.get("min") is not None else "")


def _algo_env(line: Mapping[str, Any]) -> str:
    algo = ALGO_NAMES.get(line["algo"], str(line["algo"]).upper())
    return f"{algo}, `{str(line['env']).removeprefix('robolab/')}`"


def _over_repeats(lines: list[dict[str, Any]]) -> dict[str, Any]:
    """Repeats of ``robolab compare`` in one run: the range and median of their times, and
    how many were under the target (lines that already hold a range pass as they are)."""
    if len(lines) == 1 and isinstance(lines[0].get("command_seconds"), Mapping):
        return lines[0]
    import statistics

    def summary(key: str) -> dict[str, float]:
        values = [li[key] for li in lines if li.get(key) is not None]
        if not values:
            return {}
        return {"min": min(values), "max": max(values), "median": statistics.median(values)}

    target = lines[0].get("target_seconds")
    return {
        **lines[-1],
        "repeats": len(lines),
        "command_seconds": summary("command_seconds"),
        "command_cpu_seconds": summary("command_cpu_seconds"),
        "statistics_seconds": summary("statistics_seconds"),
        "under_target": None
        if target is None
        else sum(li["command_seconds"] < target for li in lines),
    }


def _seconds_range(field: str, median: bool = False) -> Any:
    def value(line: Mapping[str, Any]) -> str:
        v = get(line, field)
        if not isinstance(v, Mapping) or v.get("min") is None:
            return "-"
        out = f"{num(2)(v['min'])} to {num(2)(v['max'])} s"
        if median and v.get("median") is not None:
            out += f", median {num(2)(v['median'])} s"
        return out

    return value


def _under(line: Mapping[str, Any]) -> str:
    if line.get("under_target") is None:
        return "-"
    return f"{line['under_target']} of {line.get('repeats', '?')}"


def _std_of_ends(field: str) -> Any:
    """The standard deviations of the interval's ends by resamples: ``500: 2.0 to 2.0``."""

    def value(line: Mapping[str, Any]) -> str:
        v = get(line, field)
        if not isinstance(v, Mapping):
            return "-"
        return "; ".join(f"{reps}: {sig(ends[0])} and {sig(ends[1])}" for reps, ends in v.items())

    return value


SWEEP = Page(
    "sweep",
    (
        Table(
            "learning",
            title="The learners across 10 seeds",
            where={"measurement": "learning"},
            key=("algo", "env"),
            columns=(
                Column("algorithm, env", _algo_env),
                Column("seeds", "seeds"),
                Column("IQM, best evaluation", _interval("iqm_best"), history=True),
                Column("IQM, final evaluation", _interval("iqm_final"), history=True),
                Column("mean, final", _interval("mean_final")),
                Column(
                    "seeds reaching 475",
                    lambda line: f"{line['seeds_reaching_target']} of {line['seeds']}",
                ),
                Column("timesteps to 475, median [q25, q75]", _quartiles),
                Column("wall per trial, median", _wall_per_trial),
            ),
        ),
        Table(
            "improvement",
            title="Probability of improvement",
            where={"measurement": "probability_of_improvement"},
            key=("env", "x", "y", "evaluation"),
            columns=(
                Column("env", "env", code),
                Column(
                    "P(X > Y)",
                    lambda line: (
                        f"P({ALGO_NAMES.get(line['x'], line['x'].upper())} > "
                        f"{ALGO_NAMES.get(line['y'], line['y'].upper())})"
                    ),
                ),
                Column("by the evaluation", "evaluation"),
                Column(
                    "value [95 % interval]",
                    lambda line: (
                        f"{num(2)(line['value'])} [{num(2)(line['low'])}, {num(2)(line['high'])}]"
                    ),
                    history=True,
                ),
            ),
        ),
        Table(
            "local",
            title="Workers and Ray",
            where={"measurement": ("local_pool", "ray")},
            key=("measurement", "trials"),
            columns=(
                Column(
                    "run",
                    lambda line: (
                        {"local_pool": "local pool", "ray": "a Ray head on 127.0.0.1"}[
                            line["measurement"]
                        ]
                        + f", {line['trials']} trials"
                    ),
                ),
                Column(
                    "2 workers",
                    lambda line: line.get("pool_2_workers_seconds", line.get("seconds")),
                    as_written(" s"),
                    history=True,
                ),
                Column("one after another", "sequential_seconds", as_written(" s")),
                Column("ratio", "ratio", times(), history=True),
                Column(
                    "overhead a trial",
                    lambda line: line.get(
                        "pool_overhead_ms_per_trial", line.get("overhead_ms_per_trial")
                    ),
                    as_written(" ms"),
                ),
                Column(
                    "same metrics.csv",
                    lambda line: line.get("same_metrics", line.get("same_metrics_as_local")),
                ),
                Column("1-min load", "load_average.0", num(1)),
                Column(
                    "target",
                    lambda line: (
                        None if "target_ratio" not in line else f"<= {line['target_ratio']}"
                    ),
                ),
                Column("met", "met", met),
            ),
        ),
        Table(
            "resume",
            title="Killed and run again",
            where={"measurement": "resume"},
            key=("trials",),
            columns=(
                Column("trials", "trials"),
                Column("done when killed", "done_when_killed"),
                Column("kept untouched", "kept_untouched", history=True),
                Column("ran on the rerun", "ran_on_rerun"),
                Column("each remaining trial ran once", "each_remaining_ran_once"),
                Column("lost", "lost", history=True),
            ),
        ),
        Table(
            "compare",
            title="How long robolab compare takes",
            where={"measurement": "compare"},
            key=("plots",),
            combine=_over_repeats,
            order=lambda line: line["plots"] == "none",
            columns=(
                Column("plots", "plots", code),
                Column("repeats", "repeats"),
                Column("the command", _seconds_range("command_seconds", median=True), history=True),
                Column("under 5 s", _under, history=True),
                Column("its CPU", _seconds_range("command_cpu_seconds")),
                Column("of which the statistics", _seconds_range("statistics_seconds")),
            ),
        ),
        Table(
            "stability",
            title="How far the printed ends move between bootstrap seeds",
            where={"measurement": "stability"},
            key=("measurement",),
            transpose=True,
            columns=(
                Column(
                    "IQM of one group (printed to its third digit), std of the ends by resamples",
                    _std_of_ends("iqm_std_of_ends.q-learning"),
                ),
                Column("its printed resolution", "iqm_printed_resolution", sig),
                Column(
                    "P(X > Y), std of the ends by resamples",
                    _std_of_ends(
                        "probability_of_improvement_std_of_ends.expected-sarsa|q-learning"
                    ),
                ),
                Column("its printed resolution", "probability_printed_resolution", sig),
            ),
        ),
    ),
)


# --- markov ----------------------------------------------------------------------------------

MARKOV_NAMES = {
    "greedy_q_learning": "greedy Q-learning",
    "random_generated_wind": "`random`",
    "random_maze": "`random` to the exit",
    "random_seed_room_wind": "`random`",
    "random_table_seed_room_wind": "a random table (one move per tile)",
}


def _exact(line: Mapping[str, Any]) -> str:
    if line.get("refused"):
        return "refused: more than " + f"{line.get('max_states', 0):,} states"
    if line.get("p_never") == 1.0:
        loops = line.get("loops") or []
        return f"never: {len(loops)} loops, " + ", ".join(
            f"{loop['states']} states with probability {sig(loop['probability'])}" for loop in loops
        )
    out = f"{num(2)(line.get('expected_moves'))}, sd {num(2)(line.get('std_moves'))}"
    if line.get("p_terminated") is not None and line["p_terminated"] < 1.0:
        out += (
            f"; {num(2)(line.get('expected_length'))} within the limit "
            f"({percent(2)(line['p_terminated'])} finish)"
        )
    return out


def _episodes(line: Mapping[str, Any]) -> str:
    if line.get("mc_loop_fractions"):
        return " and ".join(percent(1)(f) for f in line["mc_loop_fractions"]) + " end in them"
    out = f"{num(2)(line.get('mc_mean_length'))} +- {num(2)(line.get('mc_se'))}"
    if line.get("mc_terminated") is not None and line["mc_terminated"] < 1.0:
        out += f" ({percent(1)(line['mc_terminated'])} finish)"
    if line.get("no_limit_mean_moves") is not None:
        out += (
            f"; with no limit {num(2)(line['no_limit_mean_moves'])} +- "
            f"{num(2)(line['no_limit_se'])}"
        )
    return out


MARKOV = Page(
    "markov",
    (
        Table(
            "chains",
            where={"measurement": tuple(MARKOV_NAMES)},
            key=("measurement",),
            order=lambda line: list(MARKOV_NAMES).index(line["measurement"]),
            columns=(
                Column("policy", _label(MARKOV_NAMES, "measurement")),
                Column("layout", "layout"),
                Column("limit", "time_limit", num()),
                Column(
                    "states",
                    lambda line: None if line.get("refused") else line.get("states"),
                    num(),
                ),
                Column("exact: moves to finish", _exact),
                Column("episodes", "mc_episodes", num()),
                Column("episodes: mean moves", _episodes),
                Column("z", "z", sig),
                Column("chi-square p", "chi2_pvalue", num(3)),
                Column("target", "target"),
                Column("met", "met", met),
            ),
        ),
    ),
)


# --- estimation ------------------------------------------------------------------------------

ESTIMATOR_NAMES = {
    "fd": "finite differences",
    "kf": "Kalman filter",
    "sskf": "steady-state KF",
    "ekf": "EKF",
    "ukf": "UKF",
    "lmmse": "LMMSE",
    "filterpy.KalmanFilter": "bare `filterpy.kalman.KalmanFilter`",
}


def _estimator(line: Mapping[str, Any]) -> str:
    name = ESTIMATOR_NAMES.get(line["estimator"], f"`{line['estimator']}`")
    if line.get("use_controls") is False:
        name += ", on the readings alone"
    elif line["estimator"] == "lmmse":
        name += ", readings and controls"
    return name


def _estimator_order(line: Mapping[str, Any]) -> Any:
    return (
        line.get("noise_scale") or 0,
        line.get("mode") != "open-loop",
        _rank(ESTIMATOR_NAMES, line["estimator"]),
        line.get("use_controls") is False,
    )


def _anees(line: Mapping[str, Any]) -> str:
    band = line.get("anees_band") or [None, None]
    if line.get("anees") is None:
        return "-"
    inside = line.get("anees_inside")
    if inside is None and None not in band:  # a line that gives the band alone
        inside = band[0] <= line["anees"] <= band[1]
    inside = "" if inside else ", outside"
    return f"{sig(line['anees'])} [{sig(band[0])}, {sig(band[1])}]{inside}"


def _target_value(line: Mapping[str, Any]) -> str:
    if line.get("worst_deviation") is not None:
        ratios = dict(zip(line.get("components", []), line.get("ratio", []), strict=True))
        return (
            f"worst {percent(1)(line['worst_deviation'])} off over {line.get('runs')} runs "
            f"(empirical / theoretical MSE: {_named(ratios, 3)})"
        )
    if line.get("band") is not None:
        return f"{sig(line.get('value'))} in [{sig(line['band'][0])}, {sig(line['band'][1])}]"
    return sig(line.get("value"))


def _localiser(line: Mapping[str, Any]) -> str:
    """EKF, UKF, or the particle filter with its count (KLD-sampling or fixed) and likelihood."""
    if line["estimator"] != "pf":
        return ESTIMATOR_NAMES.get(line["estimator"], line["estimator"])
    count = line.get("particles")
    count = "KLD-sampling" if count == "kld" else f"{num()(count)} particles"
    likelihood = {"field": "likelihood field", "raycast": "ray casting"}.get(
        line.get("likelihood"), str(line.get("likelihood"))
    )
    return f"particle filter, {count}, {likelihood}"


ESTIMATION = Page(
    "estimation",
    (
        Table(
            "comparison",
            title="The cart-pole's state from its encoders",
            where={"measurement": "comparison"},
            key=("noise_scale", "mode", "estimator", "use_controls"),
            order=_estimator_order,
            columns=(
                Column("noise scale", "noise_scale", sig),
                Column("mode", "mode"),
                Column("estimator", _estimator),
                Column("RMSE x_dot [m/s]", "rmse.x_dot", sig, history=True),
                Column("RMSE theta_dot [rad/s]", "rmse.theta_dot", sig, history=True),
                Column("ANEES [95 % band]", _anees),
                Column("us a step", "us_per_step", sig),
                Column("runs balanced", "balanced_fraction", percent(0)),
                Column("runs", "runs"),
            ),
        ),
        Table(
            "timing",
            title="The cost of a step (predict + update)",
            where={"measurement": "timing"},
            key=("estimator",),
            order=lambda line: _rank(ESTIMATOR_NAMES, line["estimator"]),
            columns=(
                Column("estimator", _estimator),
                Column("us a step", "us_per_step", num(1), history=True),
                Column("over the bare filterpy KF", "vs_filterpy", times()),
                Column("steps timed", "steps", num()),
            ),
        ),
        Table(
            "pf_cost",
            title="The cleaner's localisers from the known start (seed-room-a, the exact walk)",
            where={"measurement": "pf_cost"},
            key=("estimator", "particles", "likelihood"),
            order=lambda line: (
                _rank(("ekf", "ukf", "pf"), line["estimator"]),
                line.get("particles") != "kld",
                str(line.get("particles")),
                line.get("likelihood") != "field",
            ),
            command="python benchmarks/estimation.py --only pf",
            columns=(
                Column("localiser", _localiser),
                Column("position RMSE", "rmse_position_mm", num(2, " mm"), history=True),
                Column("heading RMSE", "rmse_heading_mrad", num(1, " mrad")),
                Column("ANEES [95 % band]", _anees),
                Column("us a step", "us_per_step", num(), history=True),
                Column("runs x steps", lambda line: f"{line['runs']} x {line['steps']}"),
            ),
        ),
        Table(
            "pf_ratio",
            title="The cart-pole's particle filter against the Kalman filter (open loop)",
            where={"measurement": "pf_ratio"},
            key=("particles",),
            order=lambda line: line["particles"],
            command="python benchmarks/estimation.py --only pf",
            columns=(
                Column("particles", "particles", num()),
                Column("RMSE(PF) / RMSE(KF)", "rmse_ratio", lambda v: _named(v, 3)),
                Column("worst component", "worst_ratio", num(3), history=True),
                Column("ANEES [95 % band]", _anees),
                Column("KF ANEES", "kf_anees", sig),
                Column("us a step", "us_per_step", num()),
                Column("runs x steps", lambda line: f"{line['runs']} x {line['steps']}"),
            ),
        ),
        Table(
            "targets",
            title="Targets",
            where={"measurement": "target"},
            key=("target", "measured_on"),
            columns=(
                Column("target", "target"),
                Column("measured on", "measured_on"),
                Column("value", _target_value),
                Column("met", "met", met),
            ),
        ),
    ),
)


# --- estimates -------------------------------------------------------------------------------

POSE_SOURCES = {
    "true": "the simulator's truth",
    "ekf": "EKF",
    "dead-reckoning": "dead reckoning",
    "pf": "particle filter, not told the start",
}


def _thousandths(field: str) -> Any:
    """A field in m or rad as mm or mrad."""
    return lambda line: None if get(line, field) is None else get(line, field) * 1000


def _pose_order(line: Mapping[str, Any]) -> Any:
    return (
        line.get("layout") != "seed-room-a",
        line.get("layout"),
        str(line.get("policy")),
        _rank(POSE_SOURCES, line.get("pose_source")),
        line.get("seed"),
    )


OBSERVATIONS = {
    "true": "the simulator's state",
    "raw": "raw readings (`RawObservation`)",
    "kf": "the Kalman estimate (`KalmanObservation`)",
}


def _to_95(line: Mapping[str, Any]) -> str:
    value = line.get("seconds_to_95")
    return "never" if value is None else f"{sig(value)} s"


ESTIMATES = Page(
    "estimates",
    (
        Table(
            "cleaner",
            title="A policy steering from each pose source",
            where={"measurement": "cleaner_pose_source"},
            key=("layout", "policy", "pose_source", "seed"),
            order=_pose_order,
            command="python benchmarks/estimates.py --only cleaner",
            columns=(
                Column("layout", "layout"),
                Column("policy", _label(POLICY_NAMES, "policy")),
                Column("pose source", _label(POSE_SOURCES, "pose_source")),
                Column("seed", "seed"),
                Column("steps", "steps", num()),
                Column("coverage", "coverage", num(3), history=True),
                Column("time to 95 %", _to_95, history=True),
                Column("position RMSE, mm", _thousandths("rmse_position"), num(1)),
                Column("heading RMSE, mrad", _thousandths("rmse_heading"), num(1)),
                Column("collisions", "collisions", num()),
            ),
        ),
        Table(
            "tiles",
            title="The tile cleaner on its own localiser",
            where={"measurement": "tiles_pose_source"},
            key=("layout", "policy", "pose_source", "seed"),
            order=_pose_order,
            command="python benchmarks/estimates.py --only tiles",
            columns=(
                Column("layout", "layout"),
                Column("policy", _label({"exact": "the exact walk as tile moves"}, "policy")),
                Column("pose source", _label(POSE_SOURCES, "pose_source")),
                Column("seed", "seed"),
                Column("moves", "moves", num()),
                Column(
                    "coverage: true / believed",
                    lambda line: (
                        f"{num(3)(line.get('coverage'))} / {num(3)(line.get('coverage_believed'))}"
                    ),
                    history=True,
                ),
                Column("time to 95 %", _to_95, history=True),
                Column(
                    "position error at a move's end, mm: mean / max",
                    lambda line: (
                        "-"
                        if line.get("pose_source") == "true"
                        else f"{num(1)(1000 * line['position_error_mean'])} / "
                        f"{num(1)(1000 * line['position_error_max'])}"
                    ),
                ),
                Column("collisions", "collisions", num()),
            ),
        ),
        Table(
            "cartpole",
            title="Q-learning on the truth, on raw readings, on the Kalman estimate",
            where={"measurement": "cartpole_observe_summary"},
            key=("observe", "episodes"),
            order=lambda line: _rank(OBSERVATIONS, line["observe"]),
            command="python benchmarks/estimates.py --only cartpole",
            columns=(
                Column("observation", _label(OBSERVATIONS, "observe")),
                Column("training episodes", "episodes", num()),
                Column("seeds", "seeds"),
                Column("mean return", "mean_return", num(1), history=True),
                Column(
                    "each seed", lambda line: ", ".join(num(1)(r) for r in line.get("returns", []))
                ),
            ),
        ),
    ),
)


# --- localisation ----------------------------------------------------------------------------

LOCALISATION_POLICIES = {"bounce": "random bounce", "exact": "the exact walk"}
LOCALISATION_TARGETS = {"global": (30.0, 0.95), "kidnap": (60.0, 0.90)}


def _share(key: str) -> Any:
    """``within_target`` or ``localised`` of a line as ``n/runs (p %)``."""

    def of(line: Mapping[str, Any]) -> str:
        if line.get(key) is None:
            return "-"
        return f"{line[key]}/{line['runs']} ({percent(0)(line[f'{key}_fraction'])})"

    return of


def _other(estimator: str, key: str) -> Any:
    """The same figure of another estimator measured in the same run (the same case, layout
    and policy)."""

    def of(line: Mapping[str, Any], run: Sequence[Mapping[str, Any]]) -> str:
        for other in run:
            if other.get("estimator") == estimator and all(
                other.get(f) == line.get(f) for f in ("measurement", "layout", "policy")
            ):
                return _share(key)(other)
        return "-"

    return of


def _localised_target(line: Mapping[str, Any]) -> str:
    seconds, share = LOCALISATION_TARGETS[line["measurement"]]
    return met(line.get("within_target_fraction", 0.0) >= share)


def _found_table(case: str) -> Table:
    seconds, share = LOCALISATION_TARGETS[case]
    what = "localised" if case == "global" else "recovered"
    return Table(
        case,
        title=(
            "Global localisation: the start not told (times from the start)"
            if case == "global"
            else "Kidnapping: carried to a random free pose (times from the kidnapping)"
        ),
        where={"measurement": case, "estimator": "pf"},
        key=("layout", "policy"),
        order=lambda line: (_rank(LOCALISATION_POLICIES, line["policy"]), line["layout"]),
        command=f"python benchmarks/localisation.py --only {case}",
        columns=(
            Column("layout", "layout"),
            Column("policy", _label(LOCALISATION_POLICIES, "policy")),
            Column(f"PF {what} within {seconds:g} s", _share("within_target"), history=True),
            Column(f"PF {what} by the end", _share("localised")),
            Column("PF median", "median_seconds", num(2, " s")),
            Column("PF longest", "max_seconds", num(2, " s")),
            Column(f"EKF within {seconds:g} s", _other("ekf", "within_target"), with_run=True),
            Column(
                f"dead reckoning within {seconds:g} s",
                _other("dr", "within_target"),
                with_run=True,
            ),
            Column(f"target: {100 * share:.0f} % within {seconds:g} s", _localised_target),
        ),
    )


def _position_rmse_mm(line: Mapping[str, Any]) -> Any:
    rmse = line.get("rmse") or {}
    if rmse.get("px") is None or rmse.get("py") is None:
        return None
    return 1000 * (rmse["px"] ** 2 + rmse["py"] ** 2) ** 0.5


def _over_ekf(line: Mapping[str, Any], run: Sequence[Mapping[str, Any]]) -> Any:
    for other in run:
        if (
            other.get("estimator") == "ekf"
            and other.get("measurement") == "tracking"
            and other.get("layout") == line.get("layout")
        ):
            mine, ekf = _position_rmse_mm(line), _position_rmse_mm(other)
            return None if mine is None or not ekf else mine / ekf
    return None


LOCALISATION = Page(
    "localisation",
    (
        _found_table("global"),
        _found_table("kidnap"),
        Table(
            "tracking",
            title="Tracking from the known start, the exact walk",
            where={"measurement": "tracking"},
            key=("layout", "estimator"),
            order=lambda line: (
                line["layout"],
                _rank(("pf", "ekf", "ukf", "dr"), line["estimator"]),
            ),
            command="python benchmarks/localisation.py --only tracking",
            columns=(
                Column("layout", "layout"),
                Column(
                    "estimator",
                    _label({"pf": "particle filter", "dr": "dead reckoning"}, "estimator"),
                ),
                Column("position RMSE", _position_rmse_mm, num(1, " mm"), history=True),
                Column("over the EKF's", _over_ekf, times(2), with_run=True),
                Column("ANEES [95 % band]", _anees),
                Column("us a step", "us_per_step", num()),
            ),
        ),
    ),
)


# --- train_overhead --------------------------------------------------------------------------

TRAIN_OVERHEAD = Page(
    "train_overhead",
    (
        Table(
            "overhead",
            title="`robolab train` against a plain stable-baselines3 script of the same run",
            where={"measurement": "summary"},
            key=("run_command",),
            columns=(
                Column("command", "run_command", code),
                Column("CPU: robolab / SB3, median", "cpu_ratio.median", times(3), history=True),
                Column(
                    "range",
                    lambda line: (
                        f"{times(3)(line['cpu_ratio']['min'])} to "
                        f"{times(3)(line['cpu_ratio']['max'])}"
                    ),
                ),
                Column("robolab CPU, median", "robolab_cpu_s.median", num(2, " s")),
                Column("SB3 CPU, median", "sb3_cpu_s.median", num(2, " s")),
                Column("wall: robolab / SB3, median", "wall_ratio.median", times(3)),
                Column("pairs", "pairs"),
                Column("target", "target"),
                Column("met", "met", met),
            ),
        ),
    ),
)


# --- learn_cleaner ---------------------------------------------------------------------------

LEARN_LAYOUTS = ("seed-room-a", "seed-room-b", "seed-room-wind", "seed-office")
LEARN_POLICIES = {
    "known": "known map",
    "tuned": "known map, fine-tuned",
    "unknown": "unknown map",
    "wheels": "wheels (DAgger)",
}
LEARN_MODES = ("deterministic", "sample")
PHASES = (
    "gradient_updates",
    "env_steps",
    "forward",
    "evaluations",
    "imports",
    "build",
    "saving",
    "other",
)
TWIN_PARTS = (
    "move",
    "rangefinders",
    "maps_observe",
    "maps_update",
    "coverage_sweep",
    "observation_rest",
    "new_room",
    "vecenv_rest",
)


def _seconds_or_never(value: Any) -> str:
    """Simulated seconds to the goal (a mean over episodes: to 0.1 s); None: not reached."""
    return "never" if value is None else num(1, " s")(value)


def _learn_order(line: Mapping[str, Any]) -> Any:
    return (
        _rank(LEARN_LAYOUTS, line.get("layout")),
        _rank(LEARN_POLICIES, line.get("policy")),
        _rank(LEARN_MODES, line.get("mode")),
        line.get("seed") if line.get("seed") is not None else -1,
    )


def _learn_targets(line: Mapping[str, Any]) -> str:
    """Each target of a ``learned_summary`` line: the figure, its bound, met or not and by
    how much (the median over seeds against the bound)."""
    parts = []
    for t in line.get("targets") or []:
        by = "" if t.get("by") is None else f" ({t['by']:+.3f})"
        sign = ">=" if t["at_least"] else "<="
        parts.append(f"{t['figure']} {sign} {t['bound']:g}: {met(t['met'])}{by}")
    return "; ".join(parts) or "-"


def _run_name(value: Any) -> str:
    return "-" if value is None else f"`{str(value).rstrip('/').rsplit('/', 1)[-1]}`"


def _evaluations(line: Mapping[str, Any]) -> str:
    """A run's own periodic evaluations: timesteps, mean return and (where logged) coverage."""
    rows = line.get("run_evaluations") or []
    return (
        "; ".join(
            f"{r['timesteps']:,}: {r['mean_return']:.1f}"
            + ("" if r.get("mean_coverage") is None else f", {r['mean_coverage']:.3f}")
            for r in rows
        )
        or "-"
    )


def _phase_cpu(field: str, name: str) -> Any:
    """A phase's CPU seconds and its share of the whole."""

    def value(line: Mapping[str, Any]) -> str:
        seconds = get(line, f"{field}.{name}")
        if seconds is None:
            return "-"
        share = get(line, f"{field.replace('cpu_seconds', 'share')}.{name}")
        return f"{seconds:.1f} s ({100 * share:.1f} %)" if share is not None else f"{seconds} s"

    return value


LEARN_CLEANER = Page(
    "learn_cleaner",
    (
        Table(
            "learned",
            title="The learned cleaners in MuJoCo, by mode: median over seeds (min to max)",
            where={"measurement": "learned_summary"},
            key=("policy", "layout", "mode"),
            order=_learn_order,
            command="python benchmarks/learn_cleaner.py --only summary",
            columns=(
                Column("layout", "layout"),
                Column("policy", _label(LEARN_POLICIES, "policy")),
                Column("mode", "mode"),
                Column("seeds", "seeds"),
                Column("episodes", "episodes"),
                Column("coverage", "mean_coverage", spread(3), history=True),
                Column("lowest", "min_coverage", spread(3)),
                Column("reached 95 %", "reached_fraction", spread(2)),
                Column("time to 95 %, s", "mean_time_to_goal", spread(1), history=True),
                Column("/ exact walk", "time_over_exact", spread(2)),
                Column("/ boustrophedon", "time_over_boustrophedon", spread(2)),
                Column("slowest / boustrophedon", "slowest_over_boustrophedon", spread(2)),
                Column("collisions/min", "mean_collisions_per_minute", spread(2)),
                Column("targets", _learn_targets),
            ),
        ),
        Table(
            "seeds",
            title="Each seed",
            where={"measurement": "learned"},
            key=("policy", "seed", "layout", "mode"),
            order=_learn_order,
            command="python benchmarks/learn_cleaner.py --only learned",
            columns=(
                Column("layout", "layout"),
                Column("policy", _label(LEARN_POLICIES, "policy")),
                Column("mode", "mode"),
                Column("seed", "seed"),
                Column("run", "run", _run_name),
                Column("episodes", "episodes"),
                Column("coverage", "mean_coverage", num(3), history=True),
                Column("reached 95 %", "reached_fraction", percent(0)),
                Column("time to 95 %", "mean_time_to_goal", _seconds_or_never, history=True),
                Column("/ boustrophedon", "time_over_boustrophedon", times(2)),
                Column("slowest / boustrophedon", "slowest_over_boustrophedon", times(2)),
                Column("timesteps", "timesteps", num()),
                Column("training, s", "train_wall_seconds", num()),
            ),
        ),
        Table(
            "baselines",
            title="The followers and random bounce in `Cleaner-v0`",
            where={"measurement": "baseline"},
            key=("policy", "layout"),
            order=lambda line: (
                _rank(POLICY_NAMES, line["policy"]),
                _rank(LEARN_LAYOUTS, line["layout"]),
            ),
            command="python benchmarks/learn_cleaner.py --only baselines",
            columns=(
                Column("policy", _label(POLICY_NAMES, "policy")),
                Column("layout", "layout"),
                Column("episodes", "episodes"),
                Column("coverage", "mean_coverage", num(3), history=True),
                Column("reached 95 %", "reached_fraction", percent(0)),
                Column("time to 95 %", "mean_time_to_goal", _seconds_or_never, history=True),
            ),
        ),
        Table(
            "training",
            title="Training runs: the cost of the training command, and the run's own evaluations",
            where={"measurement": "train_cost"},
            key=("run",),
            order=lambda line: (_rank(LEARN_POLICIES, line.get("policy")), str(line["run"])),
            command="python benchmarks/learn_cleaner.py --only train-cost",
            columns=(
                Column("policy", _label(LEARN_POLICIES, "policy")),
                Column("run", "run", _run_name),
                Column("timesteps", "timesteps", num()),
                Column("CPU", "cpu_seconds", num(0, " s")),
                Column("wall", "wall_seconds", num(0, " s")),
                Column("timesteps per CPU s", "timesteps_per_cpu_second", num(1)),
                Column("peak memory", "max_rss_mb", num(0, " MB")),
                Column("evaluations (timesteps: mean return, coverage)", _evaluations),
            ),
        ),
        Table(
            "profile",
            title="Where a training run's CPU goes",
            where={"measurement": "profile"},
            key=("measurement",),
            transpose=True,
            command="python benchmarks/learn_cleaner.py --only profile",
            columns=(
                Column("timesteps", "timesteps", num()),
                Column("CPU", "cpu_seconds", num(1, " s")),
                Column("wall", "wall_seconds", num(0, " s")),
                Column("timesteps per CPU s", "timesteps_per_cpu_second", num(0), history=True),
                Column(
                    "timesteps per CPU s without the imports",
                    "timesteps_per_cpu_second_without_imports",
                    num(0),
                ),
                *(
                    Column(phase.replace("_", " "), _phase_cpu("phases_cpu_seconds", phase))
                    for phase in PHASES
                ),
            ),
        ),
        Table(
            "twin_step",
            title="A training step of the kinematic twin, by part (CPU per env step)",
            where={"measurement": "twin_step"},
            key=("measurement",),
            transpose=True,
            command="python benchmarks/learn_cleaner.py --only profile",
            columns=(
                Column("env steps", "env_steps", num()),
                Column("CPU per env step", "cpu_us_per_env_step", num(1, " us"), history=True),
                *(
                    Column(
                        part.replace("_", " "),
                        lambda line, p=part: (
                            "-"
                            if get(line, f"parts_us_per_env_step.{p}") is None
                            else f"{get(line, f'parts_us_per_env_step.{p}'):.1f} us "
                            f"({100 * get(line, f'parts_share.{p}'):.1f} %)"
                        ),
                    )
                    for part in TWIN_PARTS
                ),
            ),
        ),
    ),
)


# --- report_screenshot -----------------------------------------------------------------------

REPORT_SCREENSHOT = Page(
    "report_screenshot",
    (
        Table(
            "figure",
            title="The screenshot of a report page",
            where={"measurement": "figure"},
            key=("file",),
            command="python benchmarks/report_screenshot.py REPORT.html",
            columns=(
                Column("file", "file", code),
                Column("page", "page", code),
                Column("pixels", lambda line: " x ".join(map(str, line.get("pixels", [])))),
                Column("KB", lambda line: line["bytes"] / 1024, num(0), history=True),
            ),
        ),
    ),
)

PAGES: dict[str, Page] = {
    page.script: page
    for page in (
        ENV_STEP,
        RENDER,
        DEEP,
        CLEANER,
        TABULAR,
        CLEANER_MAPS,
        GENERATE,
        TEAM,
        SWEEP,
        MARKOV,
        ESTIMATION,
        ESTIMATES,
        LOCALISATION,
        TRAIN_OVERHEAD,
        LEARN_CLEANER,
        REPORT_SCREENSHOT,
    )
}


# --- the README's headline ------------------------------------------------------------------

HEADLINE_LAYOUTS = ("seed-room-a", "seed-office")


def _seconds(value: Any) -> str:
    return "never" if value is None else f"{sig(value)} s"


def _follower(policy: str) -> Any:
    """A follower's simulated time to 95 % on the headline layouts (``cleaner.py``)."""

    def figure(runs: Sequence[Run]) -> tuple[str, list[Run]] | None:
        found = [
            newest(runs, measurement="baseline", policy=policy, layout=la)
            for la in HEADLINE_LAYOUTS
        ]
        if None in found:
            return None
        times_ = [
            _seconds(line.get("simulated_seconds") if line.get("reached_goal") else None)
            for line, _ in found
        ]
        return " / ".join(times_), [run for _, run in found]

    return figure


def _learned_cleaner(runs: Sequence[Run]) -> tuple[str, list[Run]] | None:
    """The shipped cleaner's time to 95 % on the headline layouts, median over seeds, and its
    ratio to the boustrophedon follower: the newest ``learned_summary`` lines of
    ``learn_cleaner.py`` for the known-map policy in its own mode (sampled)."""
    found = [
        newest(runs, measurement="learned_summary", policy="known", mode="sample", layout=la)
        for la in HEADLINE_LAYOUTS
    ]
    if None in found:
        return None
    seconds = num(1, " s")
    times_ = " / ".join(seconds(get(line, "mean_time_to_goal.median")) for line, _ in found)
    ratios = " / ".join(times(2)(get(line, "time_over_boustrophedon.median")) for line, _ in found)
    seeds = sorted({len(line.get("seeds") or []) for line, _ in found})
    reached = " / ".join(percent(0)(get(line, "reached_fraction.median")) for line, _ in found)
    return (
        f"{times_} ({ratios} the boustrophedon follower's; {reached} of the episodes reach "
        f"95 %; median of {'/'.join(map(str, seeds))} seed{'' if seeds == [1] else 's'})",
        [run for _, run in found],
    )


def _explorer(runs: Sequence[Run]) -> tuple[str, list[Run]] | None:
    """The shipped exploring cleaner (``pretrained:cleaner-explorer``, the unknown-map run of
    seed 1) in its own mode: coverage and time to 95 % on the headline layouts."""
    found = [
        newest(runs, measurement="learned", policy="unknown", mode="sample", seed=1, layout=la)
        for la in HEADLINE_LAYOUTS
    ]
    if None in found:
        return None
    coverage = " / ".join(num(3)(line["mean_coverage"]) for line, _ in found)
    seconds = " / ".join(num(1, " s")(line.get("mean_time_to_goal")) for line, _ in found)
    reached = " / ".join(percent(0)(line.get("reached_fraction")) for line, _ in found)
    return (
        f"coverage {coverage}; {seconds} to 95 % ({reached} of the episodes reach it)",
        list({id(run): run for _, run in found}.values()),
    )


def _learners(env: str, field: str) -> Any:
    """The IQM over seeds of every learner swept on ``env`` (``sweep.py``'s learning lines)."""

    def figure(runs: Sequence[Run]) -> tuple[str, list[Run]] | None:
        rows: dict[str, tuple[dict[str, Any], Run]] = {}
        for run in runs:
            for line in run.lines:
                if line.get("measurement") == "learning" and line.get("env") == env:
                    rows[line["algo"]] = (line, run)
        if not rows:
            return None
        ranked = sorted(rows.values(), key=lambda lr: -(get(lr[0], f"{field}.value") or 0))
        text_ = ", ".join(
            f"{ALGO_NAMES.get(line['algo'], line['algo'].upper())} "
            f"{sig(get(line, f'{field}.value'))}"
            for line, _ in ranked
        )
        seeds = sorted({line.get("seeds") for line, _ in ranked})
        return f"{text_} ({'/'.join(map(str, seeds))} seeds)", [run for _, run in ranked]

    return figure


def _tabular_cartpole(runs: Sequence[Run]) -> tuple[str, list[Run]] | None:
    found = newest(runs, measurement="cartpole_q_learning")
    if found is None:
        return None
    run = found[1]
    lines = [li for li in run.lines if li.get("measurement") == "cartpole_q_learning"]
    scores = [li["greedy_mean_return_100"] for li in lines]
    met_ = sum(bool(li.get("met")) for li in lines)
    return (
        f"{', '.join(num(1)(x) for x in scores)}: {met_} of {len(lines)} seeds reach 475",
        [run],
    )


def _estimators(runs: Sequence[Run]) -> tuple[str, list[Run]] | None:
    """RMSE of the cart-pole's velocities from its encoders at the MJCF noise, open loop
    (``estimation.py``'s comparison lines)."""
    names = {"kf": "Kalman filter", "fd": "finite differences"}
    found = {
        e: newest(runs, measurement="comparison", noise_scale=1.0, mode="open-loop", estimator=e)
        for e in names
    }
    found = {e: f for e, f in found.items() if f is not None}
    if not found:
        return None
    parts = [
        f"{names[e]} {sig(get(line, 'rmse.x_dot'))} m/s and "
        f"{sig(get(line, 'rmse.theta_dot'))} rad/s"
        for e, (line, _) in found.items()
    ]
    return "; ".join(parts), [run for _, run in found.values()]


def _localised(case: str) -> Any:
    """The particle filter's runs localised within the case's target time on seed-room-a and
    seed-office, random bounce (``localisation.py``'s lines)."""

    def of(runs: Sequence[Run]) -> tuple[str, list[Run]] | None:
        found = {
            layout: newest(runs, measurement=case, layout=layout, policy="bounce", estimator="pf")
            for layout in HEADLINE_LAYOUTS
        }
        if any(f is None for f in found.values()):
            return None
        parts = [percent(0)(line["within_target_fraction"]) for line, _ in found.values()]
        seconds = LOCALISATION_TARGETS[case][0]
        ekf = [
            newest(runs, measurement=case, layout=layout, policy="bounce", estimator="ekf")
            for layout in HEADLINE_LAYOUTS
        ]
        shown = (
            " / ".join(parts) + f" of {found['seed-room-a'][0]['runs']} runs within {seconds:g} s"
        )
        if all(e is not None for e in ekf):
            shown += (
                " (EKF: "
                + " / ".join(percent(0)(e[0]["within_target_fraction"]) for e in ekf)
                + ")"
            )
        runs_shown = {id(r): r for _, r in found.values()}
        return shown, list(runs_shown.values())

    return of


def _optimum(runs: Sequence[Run]) -> tuple[str, list[Run]] | None:
    found = newest(runs, measurement="planner", layout="seed-office")
    if found is None:
        return None
    line, run = found
    return (
        f"{line['optimum_moves']} moves (proven: {text(line.get('proven_optimal'))}) against "
        f"the boustrophedon's {line['boustrophedon_moves']}",
        [run],
    )


def _env_step_speed(runs: Sequence[Run]) -> tuple[str, list[Run]] | None:
    found = newest(runs, measurement="make_speed_over_InvertedPendulum-v5")
    if found is None:
        return None
    line, run = found
    return f"{times(2)(line['value'])} as many steps a second (target {line['target']})", [run]


HEADLINE: tuple[Headline, ...] = (
    Headline(
        "learned cleaner (PPO on generated rooms, the shipped policy), time to 95 % of "
        "seed-room-a / seed-office",
        "learn_cleaner",
        _learned_cleaner,
        command="python benchmarks/learn_cleaner.py --only summary",
    ),
    Headline(
        "learned cleaner not handed the room's walls (`pretrained:cleaner-explorer`), "
        "seed-room-a / seed-office",
        "learn_cleaner",
        _explorer,
        command="python benchmarks/learn_cleaner.py --only learned",
    ),
    Headline(
        "exact-walk follower, time to 95 % of seed-room-a / seed-office (MuJoCo)",
        "cleaner",
        _follower("exact"),
    ),
    Headline("boustrophedon follower, the same", "cleaner", _follower("boustrophedon")),
    Headline("exact minimum covering walk of seed-office", "cleaner", _optimum),
    Headline(
        "`CartPole-v0` learners, IQM of the last evaluation",
        "sweep",
        _learners("robolab/CartPole-v0", "iqm_final"),
    ),
    Headline(
        "`CartPoleContinuous-v0` learners, IQM of the last evaluation",
        "sweep",
        _learners("robolab/CartPoleContinuous-v0", "iqm_final"),
    ),
    Headline(
        "Q-learning on `CartPole-v0`, 1000 episodes: `robolab evaluate` over 100 episodes",
        "tabular",
        _tabular_cartpole,
    ),
    Headline(
        "cart-pole velocities from its encoders, RMSE (open loop, MJCF noise)",
        "estimation",
        _estimators,
        command="python benchmarks/estimation.py --noise-scales 1",
    ),
    Headline(
        "particle filter, the cleaner's start not told: runs localised, seed-room-a / seed-office",
        "localisation",
        _localised("global"),
        command="python benchmarks/localisation.py --only global",
    ),
    Headline(
        "particle filter, the cleaner carried away mid-run: runs recovered, the same",
        "localisation",
        _localised("kidnap"),
        command="python benchmarks/localisation.py --only kidnap",
    ),
    Headline(
        '`gymnasium.make("robolab/CartPole-v0")` against `InvertedPendulum-v5`',
        "env_step",
        _env_step_speed,
    ),
)
