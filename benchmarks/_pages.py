"""What ``make results`` writes: the tables of each results page and the README's headline.

Each :class:`~_tables.Table` names the lines it takes (``where``), the fields that name a row
(``key``) and its columns, each a JSON field of those lines (or a function of the line) and how
it is written. The words of a row label come from the measurement's own fields; what a figure
means is said in ``docs/results.md``, around the tables.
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


PAGES: dict[str, Page] = {
    page.script: page for page in (ENV_STEP, RENDER, DEEP, CLEANER, TABULAR, CLEANER_MAPS)
}


# --- the README's headline ------------------------------------------------------------------


def _env_step_speed(runs: Sequence[Run]) -> tuple[str, list[Run]] | None:
    found = newest(runs, measurement="make_speed_over_InvertedPendulum-v5")
    if found is None:
        return None
    line, run = found
    return f"{times(2)(line['value'])} as many steps a second (target {line['target']})", [run]


HEADLINE: tuple[Headline, ...] = (
    Headline(
        '`gymnasium.make("robolab/CartPole-v0")` against `InvertedPendulum-v5`',
        "env_step",
        _env_step_speed,
    ),
)

__all__ = ["HEADLINE", "PAGES", "percent", "spread", "text"]
