"""The ``robolab`` command.

Subcommands (each with ``--help``): ``envs`` (the registered environments and their spaces),
``train`` (tabular learners and stable-baselines3 algorithms into a run directory, ``--resume``
for deep runs), ``evaluate`` (a run, a policy file or a built-in policy; ``--layout`` scores a
cleaner on a room: coverage, time to the goal, collisions per minute, against the followers:
:mod:`robolab.training.cleaning`), ``render`` (episodes of a policy to an MP4 or GIF), ``estimate``
(state estimators compared by Monte Carlo on the cart-pole or the cleaner), ``plan`` (the exact
minimum covering walk of a room, and boustrophedon), ``analyze`` (the Markov chain of a
policy on GridRoom: :mod:`robolab.training.markov`), ``sweep`` (a grid of training trials on
local workers or a Ray cluster), ``compare`` (statistics across seeds with rliable:
:mod:`robolab.training.experiments.stats`), ``report`` (one self-contained HTML page: :mod:`robolab.training.experiments.report`),
``demo`` (what ``make demo`` runs), ``export`` (a deep run's code-free policy from its SB3
files: :mod:`robolab.training.deep.safe_policy`).

A run directory may come from someone else: ``evaluate``, ``render``, ``report`` and
``train``'s ``init_from`` read its policy from files that cannot carry code, and
``--trust-pickles`` lets them read SB3's pickled files (which run the run's code).

Figures go to stdout (``--json``: exactly one JSON object); progress and logs go to stderr.
Bad input (arguments, files, layouts) ends with one line ``robolab CMD: error: ...`` and exit
status 2, never a traceback; Ctrl-C exits 130 keeping what was written, and SIGTERM stops a
command the same way (exit 143): the processes it started (ffmpeg, the plot drawer, worker
pools) end with it. This is the one module of ``robolab`` that may import ``training`` and
``estimation``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path
from typing import Any

import robolab
from robolab.fileio import check_output
from robolab.interrupts import Terminated, sigterm_as_interrupt

__all__ = ["CLIError", "build_parser", "main", "run_json"]


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def make_env(env_id: str, **kwargs: Any):
    """``gymnasium.make`` with an error that lists robolab's ids when the id is unknown; a
    team id (``robolab/TeamCleaner-v0``) gives its PettingZoo ParallelEnv."""
    import gymnasium as gym

    from robolab.team import check_env_id, check_env_kwargs, make_team

    try:
        kind = check_env_id(env_id)
        check_env_kwargs(env_id, kwargs)
    except ValueError as err:
        raise CLIError(str(err)) from None
    try:
        return make_team(env_id, **kwargs) if kind == "team" else gym.make(env_id, **kwargs)
    except TypeError as err:
        raise CLIError(f"{env_id}: {err}") from err


def _space(space: Any) -> str:
    import gymnasium as gym

    if isinstance(space, gym.spaces.Discrete):
        return f"Discrete({space.n})"
    if isinstance(space, gym.spaces.Box):
        return f"Box{space.shape} {space.dtype}"
    if isinstance(space, gym.spaces.Dict):
        return "Dict(" + ", ".join(f"{k}: {_space(v)}" for k, v in space.spaces.items()) + ")"
    return str(space)


def cmd_envs(args: argparse.Namespace) -> int:
    from robolab.team import TEAM_ENVS, make_team

    rows = []
    for env_id in robolab.ENV_IDS:
        env = make_env(env_id)
        rows.append(
            {
                "id": env_id,
                "observation_space": _space(env.observation_space),
                "action_space": _space(env.action_space),
                "max_episode_steps": env.spec.max_episode_steps,
                "control_dt": env.unwrapped.dt,
            }
        )
        env.close()
    for name in TEAM_ENVS:  # PettingZoo teams: one robot's spaces, at the default team size
        team = make_team(name)
        agent = team.possible_agents[0]
        rows.append(
            {
                "id": f"robolab/{name}",
                "robots": team.robots,
                "observation_space": _space(team.observation_space(agent)),
                "action_space": _space(team.action_space(agent)),
                "max_episode_steps": team.max_steps,
                "control_dt": getattr(team, "dt", None),
            }
        )
        team.close()
    if args.json:
        print(json.dumps({"envs": rows}))
        return 0
    width = max(len(r["id"]) for r in rows)
    obs = max(len("observation"), *(len(r["observation_space"]) for r in rows))
    act = max(len("action"), *(len(r["action_space"]) for r in rows))
    print(f"{'id':<{width}}  {'observation':<{obs}}  {'action':<{act}}  steps  dt")
    for r in rows:
        dt = "-" if r["control_dt"] is None else f"{r['control_dt']:.3f}"
        team = f"  (team of {r['robots']}, per robot)" if "robots" in r else ""
        print(
            f"{r['id']:<{width}}  {r['observation_space']:<{obs}}  {r['action_space']:<{act}}  "
            f"{r['max_episode_steps']:<6} {dt}{team}"
        )
    return 0


def _constructor_arguments(env_id: str) -> set[str]:
    """The keyword arguments an env id's class takes."""
    from robolab.team import env_arguments

    try:
        return set(env_arguments(env_id) or ())
    except ValueError as err:
        raise CLIError(str(err)) from None


def _is_builtin(policy: str) -> bool:
    from robolab.controllers import BUILTIN_POLICIES

    return policy in BUILTIN_POLICIES


def _policy_env_id(policy: str, env_id: str | None, layout: str | None = None) -> str:
    """The env a policy acts in: --env for a built-in (without it, the cleaner when a layout
    is given, else the cart-pole), the run's own env for a run."""
    if _is_builtin(policy):
        return env_id or ("robolab/Cleaner-v0" if layout is not None else "robolab/CartPole-v0")
    from robolab.training import runs
    from robolab.training.policies import run_of

    config = runs.load_config(run_of(policy))
    if env_id is not None and env_id != config["env"]:
        from robolab.team import single_robot_env

        if single_robot_env(env_id) == config["env"]:
            return env_id  # a single robot's policy on every robot of a team (TeamPolicy)
        raise CLIError(f"{policy} was trained on {config['env']}, not {env_id}; drop --env")
    return config["env"]


def render_video(
    env_id: str | None,
    policy_name: str,
    out: Path,
    *,
    episodes: int,
    seed: int,
    width: int,
    height: int,
    camera: str | None,
    overlay: bool = True,
    depth: bool = False,
    layout: str | None = None,
    max_steps: int | None = None,
    which: str = "best",
    trust_pickles: bool = False,
) -> dict[str, Any]:
    from robolab.render import record_episodes
    from robolab.training.policies import load_policy

    env_id = _policy_env_id(policy_name, env_id, layout)
    kwargs: dict[str, Any] = {"render_mode": "depth_array" if depth else "rgb_array"}
    accepted = _constructor_arguments(env_id)
    for name, value in (("width", width), ("height", height)):
        if name in accepted and value is not None:
            kwargs[name] = value
    if camera is not None:
        if "camera" not in accepted:
            raise CLIError(f"{env_id} has no cameras to choose from; drop --camera")
        kwargs["camera"] = int(camera) if camera.lstrip("-").isdigit() else camera
    if layout is not None:
        if "layout" not in accepted:
            raise CLIError(f"{env_id} takes no layout; drop --layout")
        if not _is_builtin(policy_name):
            from robolab.training.cleaning import check_layout_policy

            check_layout_policy(policy_name, env_id)  # a deep run on a cleaner env
        from robolab.generate import load_layout

        kwargs["layout"] = load_layout(layout, seed=seed)
    env, policy = load_policy(
        policy_name, env_id, which=which, trust_pickles=trust_pickles, **kwargs
    )
    label = policy_name
    if not _is_builtin(policy_name):
        # the algorithm, from the run directory's name (<env>__<algo>__<seed>__<time>)
        parts = [p for p in Path(policy_name).resolve().parts if p.count("__") >= 2]
        label = parts[-1].split("__")[1] if parts else Path(policy_name).name
    try:
        stats = record_episodes(
            env,
            policy,
            out,
            episodes=episodes,
            seed=seed,
            overlay=overlay,
            label=label,
            max_steps=max_steps,
        )
    finally:
        env.close()
    return {"env": env_id, "policy": policy_name, "seed": seed, **stats}


def _report_deep(result, config: dict[str, Any], as_json: bool) -> int:
    summary = {
        "run": str(result.run),
        "env": config["env"],
        "algo": config["algo"],
        "seed": config["seed"],
        "timesteps": result.timesteps,
        "seconds": round(result.seconds, 3),
        "interrupted": result.interrupted,
        "reached_target_at": result.reached_target_at,
        "resumed_from": result.resumed_from,
    }
    if as_json:
        print(json.dumps(summary))
    elif result.interrupted:
        print(
            f"interrupted at {result.timesteps} timesteps; checkpoint and metrics saved in {result.run}"
        )
        print(f"resume with: robolab train --resume {result.run}")
    else:
        print(f"wrote {result.run} ({result.timesteps} timesteps, {result.seconds:.1f} s)")
    return 0


def _check_seed(seed: int | None, flag: str = "--seed") -> None:
    # gymnasium seeds with a non-negative integer, NumPy's legacy seeding (SB3) below 2**32;
    # say so before anything starts
    from robolab.checks import check_seed

    if seed is not None:
        try:
            check_seed(seed, flag)
        except ValueError as err:
            raise CLIError(str(err)) from None


# Videos of more episodes than this are several videos (each episode's frames are encoded).
MAX_RENDER_EPISODES = 1_000


def _check_count(flag: str, value: int | None, high: int, what: str) -> None:
    """A count a user typed (argparse made it an int), in [1, high], before anything starts
    (None: not given)."""
    if value is not None and value < 1:
        raise CLIError(f"{flag} must be >= 1, got {value}")
    if value is not None and value > high:
        raise CLIError(f"{flag} must be at most {high} ({what}), got {value}")


def _report_tabular(result, config: Any, as_json: bool) -> int:
    def strip(ev: dict[str, Any] | None) -> dict[str, Any] | None:
        return None if ev is None else {k: v for k, v in ev.items() if k != "returns"}

    summary = {
        "run": str(result.run),
        "env": config.env,
        "algo": config.algo,
        "seed": config.seed,
        "episodes": result.episodes,
        "timesteps": result.timesteps,
        "eval_timesteps": result.eval_timesteps,
        "seconds": round(result.seconds, 3),
        "interrupted": result.interrupted,
        "solved_at_episode": result.solved_at,
        "resumed_from": result.resumed_from,
        "last_eval": strip(result.last_eval),
        "best_eval": strip(result.best_eval),
    }
    if as_json:
        print(json.dumps(summary))
        return 0
    if result.interrupted:
        print(
            f"interrupted after {result.episodes} episodes; kept the Q-table, the metrics and a "
            "checkpoint"
        )
        print(f"resume with: robolab train --resume {result.run}")
    print(
        f"wrote {result.run} ({result.episodes} episodes, {result.timesteps} steps, "
        f"{result.seconds:.1f} s)"
    )
    if result.best_eval:
        ev = result.best_eval
        print(
            f"best greedy evaluation: return {ev['mean_return']:.2f} +- {ev['std_return']:.2f} "
            f"at episode {ev['episode']} (q_table_best.npz, what evaluate and render use; "
            "--final for q_table.npz)"
        )
    if result.last_eval and result.last_eval is not result.best_eval:
        ev = result.last_eval
        print(f"last greedy evaluation: return {ev['mean_return']:.2f} +- {ev['std_return']:.2f}")
    return 0


def _config_sources(args: argparse.Namespace) -> dict[str, Any]:
    """What `train` resolves a tabular or a deep config from, besides env, algo and length:
    the --config file, the key=value overrides (a ConfigError if malformed) and --seed."""
    from robolab.training.config import parse_overrides

    return {
        "config_file": args.config,
        "overrides": parse_overrides(args.overrides),
        "seed": args.seed,
    }


def cmd_train(args: argparse.Namespace) -> int:
    result = _train(args)
    if args.report:
        from robolab.training.experiments.report import write_report

        page = write_report(result.run, progress=_log, trust_pickles=args.trust_pickles)
        _log(f"train: wrote {page}")
    return 0


def _train(args: argparse.Namespace):
    """Train (or resume) as ``args`` say, print the summary, return the result."""
    from robolab.training.config import TABULAR_ALGOS, ConfigError, resolve
    from robolab.training.deep.run import DEEP_ALGOS, resolve_deep, resume_deep, train_deep
    from robolab.training.tabular.loop import resume_tabular, train_tabular

    _check_seed(args.seed)
    if args.resume is not None:
        if (
            args.env
            or args.algo
            or args.config
            or args.overrides
            or args.episodes
            or args.seed is not None
        ):
            raise CLIError(
                "--resume continues a run with its own config; drop --env, --algo, --config, "
                "--episodes, --seed and key=value"
            )
        from robolab.training import runs
        config = runs.load_config(args.resume)
        if config["algo"] in TABULAR_ALGOS and _is_team(config["env"]):
            raise CLIError(
                f"{args.resume} is a team run: team runs are not checkpointed, so they cannot "
                "be resumed; train again"
            )
        try:
            if config["algo"] in TABULAR_ALGOS:
                result = resume_tabular(args.resume, progress=not args.json)
                from robolab.training.config import from_run_config

                _report_tabular(result, from_run_config(config, args.resume), args.json)
                return result
            result = resume_deep(args.resume, progress=not args.json)
        except ConfigError as err:
            raise CLIError(str(err)) from err
        _report_deep(result, runs.load_config(result.run), args.json)
        return result
    if not args.env or not args.algo:
        raise CLIError("give --env and --algo (or --resume RUN)")
    check_output(args.runs, "directory", "--runs")
    if args.algo not in TABULAR_ALGOS + DEEP_ALGOS:
        raise CLIError(
            f"unknown algorithm {args.algo!r}; robolab trains "
            f"{', '.join(TABULAR_ALGOS + DEEP_ALGOS)}"
        )
    if args.algo in TABULAR_ALGOS and _is_team(args.env):
        return _train_team(args)
    make_env(args.env).close()  # an unknown id fails here, before anything trains
    if args.algo in DEEP_ALGOS:
        if args.episodes is not None:
            raise CLIError("deep algorithms train for timesteps: use --timesteps N")
        try:
            config = resolve_deep(
                args.env, args.algo, n_timesteps=args.timesteps, **_config_sources(args)
            )
            make_env(config.env, **config.env_kwargs).close()
            result = train_deep(
                config,
                runs_root=args.runs,
                progress=not args.json,
                trust_pickles=args.trust_pickles,
            )
        except ConfigError as err:
            raise CLIError(str(err)) from err
        _report_deep(result, config.to_dict(), args.json)
        return result
    try:
        config = resolve(args.env, args.algo, episodes=args.episodes, **_config_sources(args))
        make_env(config.env, **config.env_kwargs).close()  # bad env arguments fail early too
    except ConfigError as err:
        raise CLIError(str(err)) from err
    result = train_tabular(config, runs_root=args.runs, progress=not args.json)
    _report_tabular(result, config, args.json)
    return result


def _is_team(env_id: str) -> bool:
    from robolab.team import team_env_id

    return team_env_id(env_id) is not None


def _train_team(args: argparse.Namespace):
    """Independent tabular learners, one per robot, on a team env."""
    from robolab.training.config import ConfigError, resolve
    from robolab.training.tabular.team import train_team_tabular
    from robolab.training.team_runs import make_team_env

    try:
        config = resolve(args.env, args.algo, episodes=args.episodes, **_config_sources(args))
        make_team_env(config.to_dict()).close()  # bad env arguments fail before the run
        result = train_team_tabular(config, runs_root=args.runs, progress=not args.json)
    except ConfigError as err:
        raise CLIError(str(err)) from err
    _report_tabular(result, config, args.json)
    return result


def _which(args: argparse.Namespace) -> str:
    return "final" if args.final else "best"


def cmd_evaluate(args: argparse.Namespace) -> int:
    from robolab.training.config import MAX_EVAL_EPISODES
    from robolab.training.evaluate import evaluate
    from robolab.training.policies import load_policy, policy_source

    _check_count("--episodes", args.episodes, MAX_EVAL_EPISODES, "episodes to evaluate")
    _check_seed(args.seed)
    env_id = _policy_env_id(args.policy, args.env, args.layout)
    if _is_team(env_id) and not _is_deep_team(env_id) and not _is_builtin(args.policy):
        from robolab.training.tabular.team import evaluate_team_run, format_team

        if args.layout is not None:
            raise CLIError("a team run acts in the room it was trained on; drop --layout")
        _log("evaluate: solving the exact team plan to compare with (up to 60 s)")
        result = evaluate_team_run(
            args.policy, _which(args), seed=args.seed, trust_pickles=args.trust_pickles
        )
        print(json.dumps(result) if args.json else format_team(result))
        return 0
    if _is_deep_team(env_id) or args.overrides:
        result = evaluate_team(
            env_id,
            args.policy,
            args.overrides,
            args.layout,
            args.episodes,
            args.seed,
            _which(args),
            trust_pickles=args.trust_pickles,
        )
        if args.json:
            print(json.dumps(result))
        else:
            t95 = result["mean_time_to_95"]
            print(
                f"{args.policy} on {env_id} ({result['robots']} robots, {result['layout']}): "
                f"coverage {result['mean_coverage']:.3f}, time to 95% "
                + ("never" if t95 is None else f"{t95:.1f} s")
                + f" ({result['reached_95']}/{args.episodes} episodes), robot-robot "
                f"collisions {result['robot_collisions']}, all collisions {result['collisions']}"
                + (
                    ""
                    if result["policy_file"] is None
                    else f" ({result['which']}: {Path(result['policy_file']).name})"
                )
            )
        return 0
    kwargs: dict[str, Any] = {}
    if args.layout is not None:
        from robolab.training.cleaning import evaluate_cleaning, format_cleaning, is_cleaner_env

        if is_cleaner_env(env_id):
            result = evaluate_cleaning(
                args.policy,
                args.layout,
                args.episodes,
                args.seed,
                env_id=env_id,
                which=_which(args),
                trust_pickles=args.trust_pickles,
            )
            print(json.dumps(result) if args.json else format_cleaning(result))
            return 0
        if "layout" not in _constructor_arguments(env_id):
            raise CLIError(f"{env_id} takes no layout; --layout evaluates cleaners: drop it")
        if not _is_builtin(args.policy):
            raise CLIError(
                f"{env_id} is not a cleaner: a policy trained on it acts in the layout it was "
                "trained on; drop --layout"
            )
        from robolab.generate import load_layout

        kwargs["layout"] = load_layout(args.layout, seed=args.seed)
    trust = args.trust_pickles
    env, policy = load_policy(
        args.policy, env_id, which=_which(args), trust_pickles=trust, **kwargs
    )
    result = evaluate(env, policy, args.episodes, seed=args.seed)
    source = policy_source(args.policy, _which(args), trust_pickles=trust)
    result = {
        "policy": args.policy,
        "env": env_id,
        "which": None if source is None else _which(args),
        "policy_file": None if source is None else str(source),
        **{k: v for k, v in result.items() if k != "returns"},
    }
    if args.json:
        print(json.dumps(result))
        return 0
    line = f"{args.policy} on {env_id}: return {result['mean_return']:.2f} +- {result['std_return']:.2f} over {args.episodes} episodes"
    if result["success_rate"] is not None:
        line += f", success {100 * result['success_rate']:.0f}%"
    if "mean_coverage" in result:
        line += f", coverage {result['mean_coverage']:.3f}"
    if result["policy_file"] is not None:
        line += f" ({result['which']}: {Path(result['policy_file']).name})"
    print(line)
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from robolab.render import VIDEO_SUFFIXES, check_frame_size

    check_output(args.out, "file", suffixes=VIDEO_SUFFIXES)
    check_frame_size(args.width, args.height, what="video")  # before any GL setup
    from robolab.checks import MAX_EPISODE_STEPS

    _check_count("--episodes", args.episodes, MAX_RENDER_EPISODES, "episodes in one video")
    _check_count("--max-steps", args.max_steps, MAX_EPISODE_STEPS, "env steps per episode")
    _check_seed(args.seed)
    # ``robolab render RUN`` as ``robolab evaluate RUN``: a positional without "=" is the policy.
    named = [o for o in args.overrides if "=" not in o]
    if named:
        if len(named) > 1 or args.policy != "random":
            raise CLIError(f"render one policy: --policy RUN or RUN, got {named + [args.policy]}")
        args.policy = named[0]
        args.overrides = [o for o in args.overrides if "=" in o]
    env_id = _policy_env_id(args.policy, args.env, args.layout)
    if _is_team(env_id) or args.overrides:
        if _is_deep_team(env_id) or args.overrides:
            stats = render_team_video(env_id, args, Path(args.out))
        elif _is_builtin(args.policy):
            raise CLIError(f"{env_id} renders team runs: give a run directory")
        else:
            stats = render_team_run(args, Path(args.out))
        if args.json:
            print(json.dumps(stats))
        else:
            print(
                f"wrote {stats['path']} ({stats['frames']} frames; coverage {stats['coverage']:.3f})"
            )
        return 0
    stats = render_video(
        args.env,
        args.policy,
        Path(args.out),
        episodes=args.episodes,
        seed=args.seed,
        width=args.width,
        height=args.height,
        camera=args.camera,
        overlay=not args.no_overlay,
        depth=args.depth,
        layout=args.layout,
        max_steps=args.max_steps,
        which=_which(args),
        trust_pickles=args.trust_pickles,
    )
    if args.json:
        print(json.dumps(stats))
    else:
        returns = ", ".join(f"{r:.1f}" for r in stats["returns"])
        print(f"wrote {stats['path']} ({stats['frames']} frames; returns: {returns})")
    return 0


# -- teams (robolab/TeamCleaner-v0: a PettingZoo ParallelEnv, not a Gymnasium env) -----------
def _is_deep_team(env_id: str) -> bool:
    """A team env of physics robots (TeamCleaner-v0), which the deep path trains."""
    from robolab.training.deep.run import is_team_env

    return is_team_env(env_id)


def _team_setup(
    env_id: str,
    policy_name: str,
    overrides: list[str],
    layout: str | None,
    seed: int,
    which: str,
    trust_pickles: bool = False,
    **env_kwargs: Any,
):
    """The team env and its policy: a built-in (``exact``: the team follower on the team
    walks, ``bounce``: random-bounce robots, ``random``) or a deep run's shared policy."""
    from robolab.training.config import ConfigError, parse_overrides

    if not _is_deep_team(env_id):
        raise CLIError(f"key=value settings ({' '.join(overrides)}) are for team envs; drop them")
    try:
        settings = parse_overrides(overrides)
    except ConfigError as err:
        raise CLIError(str(err)) from err
    if set(settings) - {"env_kwargs"}:
        raise CLIError(f"only env_kwargs.NAME=VALUE settings go here, got {overrides}")
    kwargs = dict(settings.get("env_kwargs") or {})
    run_config = None
    if not _is_builtin(policy_name):
        from robolab.training import runs
        from robolab.training.policies import run_of

        config = runs.load_config(run_of(policy_name))
        if config["env"] == env_id:  # not a single robot's run driving a team
            run_config = config
    if layout is not None:
        from robolab.generate import load_layout

        kwargs["layout"] = load_layout(layout, seed=seed)
    if run_config is not None:  # the run's own team: its env_kwargs and its time limit
        from robolab.training.team_runs import make_team_env

        env = make_team_env(run_config, **{**kwargs, **env_kwargs})
    else:
        env = make_env(env_id, **{**kwargs, **env_kwargs})
    from robolab.controllers import TeamBounce, TeamWalkFollower, team_walks
    from robolab.team import TeamPolicy

    if policy_name == "exact":
        policy = TeamWalkFollower(env, team_walks(env.layout, env.robots))
    elif policy_name == "bounce":
        policy = TeamBounce(env, seed)
    elif policy_name == "random":
        spaces = {a: env.action_space(a) for a in env.possible_agents}
        for i, space in enumerate(spaces.values()):
            space.seed(seed + i)

        def policy(obs: dict[str, Any]) -> dict[str, Any]:
            return {a: spaces[a].sample() for a in obs}

    elif _is_builtin(policy_name):
        raise CLIError(f"{env_id} takes the built-in policies exact, bounce and random")
    else:
        from robolab.training.policies import DeepPolicy

        policy = TeamPolicy(
            DeepPolicy(run_of(policy_name), which=which, seed=seed, trust_pickles=trust_pickles)
        )
    return env, policy


def evaluate_team(
    env_id: str,
    policy_name: str,
    overrides: list[str],
    layout: str | None,
    episodes: int,
    seed: int,
    which: str = "best",
    *,
    trust_pickles: bool = False,
) -> dict[str, Any]:
    """A team policy over ``episodes`` (seeds seed, seed + 1, ...): coverage, time to 95 %,
    robot-robot collisions."""
    import numpy as np

    from robolab.team import team_episode

    env, policy = _team_setup(env_id, policy_name, overrides, layout, seed, which, trust_pickles)
    try:
        rows = [team_episode(env, policy, seed + e) for e in range(episodes)]
    finally:
        env.close()
    times = [r["time_to_95"] for r in rows if r["time_to_95"] is not None]
    # A run's policy file (best_policy.json, or policy.json with --final or without a best).
    source = getattr(getattr(policy, "policy", None), "path", None)
    return {
        "policy": policy_name,
        "env": env_id,
        "which": None if source is None else which,
        "policy_file": None if source is None else str(source),
        "robots": env.robots,
        "layout": env.layout.name,
        "episodes": episodes,
        "mean_coverage": float(np.mean([r["coverage"] for r in rows])),
        "mean_time_to_95": float(np.mean(times)) if len(times) == episodes else None,
        "reached_95": len(times),
        "robot_collisions": int(sum(r["robot_collisions"] for r in rows)),
        "collisions": int(sum(r["collisions"] for r in rows)),
        "mean_team_return": float(np.mean([r["team_return"] for r in rows])),
        "mean_seconds": float(np.mean([r["seconds"] for r in rows])),
    }


def render_team_video(env_id: str, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """The team's episodes to a video: the top view, each robot's trail in its colour."""
    from robolab.team import record_team_video

    env, policy = _team_setup(
        env_id,
        args.policy,
        args.overrides,
        args.layout,
        args.seed,
        _which(args),
        args.trust_pickles,
        render_mode="rgb_array",
        width=args.width,
        height=args.height,
    )
    try:
        stats = record_team_video(
            env,
            policy,
            out,
            episodes=args.episodes,
            seed=args.seed,
            overlay=not args.no_overlay,
            label=args.policy,
            max_steps=args.max_steps,
        )
    finally:
        env.close()
    return {"env": env_id, "policy": args.policy, "seed": args.seed, **stats}


def render_team_run(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """A tabular team run's greedy team (robolab/TeamGrid-v0) to a video, in its own room."""
    from robolab.team import record_team_video
    from robolab.training import runs
    from robolab.training.policies import run_of, team_run_policy
    from robolab.training.team_runs import make_team_env

    if args.layout is not None:
        raise CLIError("a team run acts in the room it was trained on; drop --layout")
    run = run_of(args.policy)
    env = make_team_env(runs.load_config(run), render_mode="rgb_array")
    try:
        stats = record_team_video(
            env,
            team_run_policy(run, env, _which(args), trust_pickles=args.trust_pickles),
            out,
            episodes=args.episodes,
            seed=args.seed,
            overlay=not args.no_overlay,
            label=Path(args.policy).name,
            max_steps=args.max_steps,
        )
    finally:
        env.close()
    return {"env": runs.load_config(run)["env"], "policy": args.policy, "seed": args.seed, **stats}


# robolab.estimation.compare.MODES, spelt out so that building the parser imports no estimation code
# (tests/estimation/test_estimate_cli.py checks that they agree).
ESTIMATE_MODES = ("open-loop", "closed-loop")


def cmd_estimate(args: argparse.Namespace) -> int:
    from robolab.estimation.compare import compare

    check_output(args.out, "directory")  # before the estimators run, not after
    if args.env not in robolab.ENV_IDS:
        make_env(args.env)  # the unknown-id error, with the list of ids
    # Options left unset take the library's defaults (estimators, force disturbance).
    chosen: dict[str, Any] = {} if args.estimators is None else {"estimators": args.estimators}
    # What both comparisons take.
    chosen |= {
        "runs": args.runs,
        "steps": args.steps,
        "noise_scale": args.noise_scale,
        "seed": args.seed,
        "progress": None if args.json else _log,
    }
    if args.env == "robolab/Cleaner-v0":
        from robolab.estimation.compare import compare_cleaner

        result = compare_cleaner(args.layout, **chosen)
    else:
        if args.sigma_force is not None:
            chosen["sigma_force"] = args.sigma_force
        result = compare(
            args.env, **chosen, mode=args.mode, lmmse_controls=not args.lmmse_no_controls
        )
    return _print_written(result, result.write(args.out), args.json)


def _print_written(result: Any, files: dict[str, Path], as_json: bool) -> int:
    """A comparison's table (or one JSON object with its files) and the files it wrote."""
    if as_json:
        print(json.dumps(result.to_dict() | {"files": {k: str(v) for k, v in files.items()}}))
        return 0
    print(result.table())
    print(f"wrote {', '.join(str(p) for p in files.values())}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """Exit 0 when every trial is done, 1 when some failed (listed) or a Ray cluster went
    away, 130 when interrupted; rerunning the command runs what is left."""
    from robolab.training.experiments.sweep import default_out, load_spec, run_sweep

    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else default_out(args.spec)
    check_output(out, "directory")
    result = run_sweep(spec, out, workers=args.workers, address=args.address)
    page = None
    if args.report and not result.interrupted and result.done:
        from robolab.training.experiments.report import write_report

        page = write_report(result.out, progress=None if args.json else _log)
    summary = {
        "out": str(result.out),
        "trials": result.trials,
        "done": result.done,
        "kept": result.kept,
        "ran": result.ran,
        "failed": result.failed,
        "failed_trials": result.failed_trials,
        "interrupted": result.interrupted,
        "stopped": result.stopped,
        "seconds": round(result.seconds, 3),
        "report": None if page is None else str(page),
    }
    left = result.trials - result.done
    if args.json:
        print(json.dumps(summary))
    else:
        if result.stopped:
            print(f"sweep stopped: {result.stopped}")
        print(
            f"wrote {result.out}: {result.done} of {result.trials} trials done "
            f"({result.kept} kept from before, {result.ran} run now, {result.failed} failed; "
            f"{result.seconds:.1f} s); trials.csv lists them"
        )
        for failed in result.failed_trials:
            print(f"failed: {failed['trial']}: {failed['error']}")
        if left:
            print(f"run the same command again to resume: it runs the {left} left")
        if page is not None:
            print(f"wrote {page}")
    if result.interrupted:
        return 130
    return 1 if result.failed or result.stopped else 0


def _plan_team(args: argparse.Namespace, layout: Any, result: dict[str, Any]) -> int:
    """``plan --robots k``: the least-makespan team of k covering walks."""
    from robolab import planning

    if not 1 <= args.robots <= planning.MAX_TEAM:
        raise CLIError(f"--robots must be 1 to {planning.MAX_TEAM}, got {args.robots}")
    plan = planning.team_coverage(layout, args.robots, time_limit=args.time_limit)
    single = plan.certificate["single_robot_moves"]
    result |= {
        "robots": plan.robots,
        "team": plan.to_dict(),
        "single_robot_moves": single,
        "speedup": single / plan.makespan if plan.makespan else 1.0,
    }
    if args.json:
        print(json.dumps(result))
        return 0
    proof = "proven optimal" if plan.optimal else f"gap {100 * plan.gap:.1f}%"
    print(
        f"{plan.layout}: {plan.robots} robots, makespan {plan.makespan} moves (lower bound "
        f"{plan.lower_bound}, {proof}; {plan.method}, {plan.seconds:.1f} s); one robot: {single} "
        f"moves, speedup {result['speedup']:.2f}x (ideal {plan.robots}x)"
    )
    for r, walk in enumerate(plan.walks):
        tiles = " ".join(f"{t[0]},{t[1]}" for t in walk)
        print(f"robot_{r}: {len(walk) - 1} moves: {tiles}")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from robolab import planning
    from robolab.generate import load_layout

    _check_seed(args.seed)
    layout = load_layout(args.layout, seed=args.seed)
    result: dict[str, Any] = {"layout": layout.name, "free_tiles": len(layout.free_tiles)}
    calm = layout.without_push_tiles()
    if layout.has_push_tiles:
        _log(f"plan: {layout.name} has push tiles; planning the same room without them")
        result["planned_without_push_tiles"] = True
    if not args.time_limit > 0:
        raise CLIError(f"--time-limit must be a positive number of seconds, got {args.time_limit}")
    if args.robots is not None:
        return _plan_team(args, calm, result)
    # One budget for both walks; the exact solver makes the boustrophedon walk first and, when
    # the limit runs out, returns the best walk it has with its proven gap.
    exact = planning.exact_coverage(calm, time_limit=args.time_limit, best_effort=True)
    if exact.method == "boustrophedon":
        sweep = exact
    elif exact.optimal or "gap" not in exact.certificate:
        sweep = planning.boustrophedon(calm)
    else:  # the time limit ran out before the lawn-mower walk could be made
        sweep = None
    result["exact"] = exact.to_dict()
    result["boustrophedon"] = None if sweep is None else sweep.to_dict()
    if layout.exit is not None:
        walks = planning.maze_walks(calm)
        result["maze"] = {
            "entry_to_exit_moves": walks["entry_to_exit_moves"],
            "exit_to_entry_moves": walks["exit_to_entry_moves"],
            "mean_moves": walks["mean_moves"],
            "entry_to_exit": [list(t) for t in walks["entry_to_exit"].tiles],
            "exit_to_entry": [list(t) for t in walks["exit_to_entry"].tiles],
        }
    if args.json:
        print(json.dumps(result))
        return 0
    print(planning.summary(exact, calm))
    if not exact.optimal and "gap" in exact.certificate:
        print(
            f"time limit: the exact solver ran out of time after {args.time_limit:g} s; best walk "
            f"{exact.moves} moves, at most {100 * exact.certificate['gap']:.1f}% above the optimum"
        )
    print()
    if sweep is None:
        print("boustrophedon: not made within the time limit")
    else:
        best = "the optimum" if exact.optimal else "the best walk found"
        ratio = sweep.moves / exact.moves if exact.moves else 1.0
        print(f"boustrophedon: {sweep.moves} moves ({ratio:.2f}x {best})")
    if "maze" in result:
        maze = result["maze"]
        print(
            f"maze: entry->exit {maze['entry_to_exit_moves']} moves, exit->entry "
            f"{maze['exit_to_entry_moves']} moves, mean {maze['mean_moves']:.1f}"
        )
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    import time

    from robolab.training.markov import analyze_policy
    from robolab.training.policies import load_policy, policy_source

    room = {"layout": args.layout, "task": args.task}
    room |= {"push_prob": args.push_prob, "sensing_error": args.sensing_error}
    room = {k: v for k, v in room.items() if v is not None}
    limit = {}
    if args.max_episode_steps is not None:
        if args.max_episode_steps < 1:
            raise CLIError(f"--max-episode-steps must be >= 1, got {args.max_episode_steps}")
        limit["max_episode_steps"] = args.max_episode_steps
    if _is_builtin(args.policy):
        env, policy = load_policy(args.policy, "robolab/GridRoom-v0", **room, **limit)
    elif room:
        flags = ", ".join("--" + k.replace("_", "-") for k in room)
        raise CLIError(f"a run acts in the room it was trained in; drop {flags}")
    else:
        env, policy = load_policy(args.policy, which=_which(args), **limit)
    options = {"horizon": args.horizon, "progress": _log}
    if args.max_states is not None:
        options["max_states"] = args.max_states
    start = time.perf_counter()
    analysis = analyze_policy(env, policy, **options)
    source = policy_source(args.policy, _which(args))
    result = {
        "policy": args.policy,
        "policy_file": None if source is None else str(source),
        **analysis.to_dict(),
        "seconds": round(time.perf_counter() - start, 3),
    }
    print(json.dumps(result) if args.json else analysis.summary())
    return 0


def _plots(text: str) -> tuple[str, ...]:
    """``--plots``: comma-separated names of robolab.training.experiments.stats.PLOTS, or none."""
    from robolab.training.experiments.stats import PLOTS

    chosen = tuple(p.strip() for p in text.split(",") if p.strip())
    if chosen in ((), ("none",)):
        return ()
    for plot in chosen:
        if plot not in PLOTS:
            import difflib

            close = difflib.get_close_matches(plot, PLOTS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise CLIError(
                f"--plots: unknown plot {plot!r}{hint}; give some of {', '.join(PLOTS)}, or none"
            )
    return chosen


def _normalize_ranges(words: list[str] | None) -> dict[str, tuple[float, float]]:
    """``--normalize-range ENV=LOW:HIGH`` words as ``{env: (low, high)}``."""
    ranges: dict[str, tuple[float, float]] = {}
    for word in words or []:
        env, _, span = word.rpartition("=")
        low, _, high = span.partition(":")
        try:
            pair = (float(low), float(high))
        except ValueError:
            pair = None
        if not env or pair is None:
            raise CLIError(f"--normalize-range {word!r}: give ENV=LOW:HIGH, e.g. CartPole-v0=0:500")
        ranges[env] = pair
    return ranges


def _tell_left_out(result: Any) -> None:
    """Every trial a comparison left out, with its reason, on stderr."""
    bad = [item for item in result.left_out if item["kind"] == "cannot be scored"]
    unfinished = [item for item in result.left_out if item["kind"] != "cannot be scored"]
    for items, what in ((bad, "warning: left out"), (unfinished, "note: left out")):
        if items:
            kind = "cannot be scored" if items is bad else "did not finish"
            trials = "trial that" if len(items) == 1 else "trials that"
            _log(f"robolab compare: {what} {len(items)} {trials} {kind}:")
            for item in items:
                _log(f"  {item['reason']}")
    for folder in result.unscored_dirs:
        _log(f"robolab compare: warning: {folder} yields no trial that could be scored")


def cmd_compare(args: argparse.Namespace) -> int:
    from robolab.training.experiments.compare_inputs import Unscorable
    from robolab.training.experiments.compare_plots import write as write_comparison
    from robolab.training.experiments.stats import compare

    plots = _plots(args.plots)
    ranges = _normalize_ranges(args.normalize_range)
    if ranges and args.normalize is None:
        raise CLIError("--normalize-range needs --normalize min-max")
    out = (
        Path(args.out)
        if args.out
        else (Path(args.dirs[0]) if len(args.dirs) == 1 else Path("runs/compare"))
    )
    if args.out or len(args.dirs) > 1:  # (the default DIR is an input compare checks itself)
        check_output(out, "directory")
    with contextlib.ExitStack() as stack:
        drawer = None
        if plots:
            from robolab.training.experiments.compare_plots import Drawer

            # draws each plot while the statistics after it are computed
            drawer = stack.enter_context(Drawer(out, plots))
        try:
            result = compare(
                args.dirs,
                by=args.by or (),
                score=args.score,
                which="best" if args.best else "final",
                target=args.target,
                component=args.component,
                reps=args.reps,
                poi_reps=args.poi_reps,
                seed=args.seed,
                curves="curves" in plots,
                profiles="profiles" in plots,
                ready=drawer.submit if drawer else None,
                skip_bad=args.skip_bad,
                normalize=args.normalize,
                ranges=ranges,
                progress=lambda message: _log(f"compare: {message}"),
            )
        except Unscorable as err:
            hint = "or give --skip-bad to leave out the runs that cannot be scored"
            raise CLIError(str(Unscorable(err.left_out, hint))) from None
        _tell_left_out(result)
        files = write_comparison(result, out, plots, drawer=drawer)
    return _print_written(result, files, args.json)


def cmd_report(args: argparse.Namespace) -> int:
    from robolab.training.experiments.report import write_report

    if args.out is not None:
        check_output(args.out, "file", suffixes=(".html",))
    page = write_report(
        args.path,
        args.out,
        video=not args.no_video,
        progress=_log,
        trust_pickles=args.trust_pickles,
    )
    print(f"wrote {page}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from robolab.training.config import ConfigError
    from robolab.training.deep.run import export_run

    try:
        written = export_run(args.run, args.which)
    except ConfigError as err:
        raise CLIError(str(err)) from err
    if args.json:
        print(json.dumps({"run": args.run, "written": [str(p) for p in written]}))
        return 0
    for path in written:
        beside = ", ".join(json.loads(path.read_text())["files"].values())
        print(f"wrote {path} ({beside})")
    return 0


DEMO_VIDEOS = (
    ("robolab/CartPole-v0", "lqr", "cartpole_lqr.mp4"),
    ("robolab/CartPole-v0", "random", "cartpole_random.mp4"),
    ("robolab/Cleaner-v0", "exact", "cleaner_exact.mp4"),
)


def _demo_show_run(run: Path, out: Path, name: str, seed: int) -> None:
    """Copy a run's learning curve to ``out/<name>_curve.png`` and record its policy."""
    import shutil

    curve = out / f"{name}_curve.png"
    shutil.copyfile(run / "learning_curve.png", curve)
    stats = render_video(
        None,
        str(run),
        out / f"{name}.mp4",
        episodes=1,
        seed=seed,
        width=640,
        height=480,
        camera=None,
    )
    print(f"wrote {curve} and {stats['path']} (return {stats['returns'][0]:.0f})")


def cmd_demo(args: argparse.Namespace) -> int:
    check_output(args.out, "directory")
    from robolab.training.bandits import plot_testbed, run_testbed
    from robolab.training.config import resolve
    from robolab.training.tabular.loop import train_tabular

    _check_seed(args.seed)
    out = Path(args.out)
    for env_id, policy, name in DEMO_VIDEOS:
        path = out / name
        _log(f"demo: {policy} policy on {env_id} -> {path}")
        stats = render_video(
            env_id, policy, path, episodes=1, seed=args.seed, width=640, height=480, camera=None
        )
        print(f"wrote {stats['path']} ({stats['frames']} frames, return {stats['returns'][0]:.1f})")

    from robolab.assets import models_dir

    learned = models_dir() / "pretrained" / "cleaner"
    path = out / "cleaner_learned_office.mp4"
    _log(
        f"demo: the learned cleaner ({learned}, trained on generated rooms) on seed-office -> {path}"
    )
    stats = render_video(
        None,
        str(learned),
        path,
        episodes=1,
        seed=args.seed,
        width=640,
        height=480,
        camera=None,
        layout="seed-office",
    )
    print(f"wrote {stats['path']} ({stats['frames']} frames, return {stats['returns'][0]:.1f})")

    _log("demo: Q-learning on robolab/CartPole-v0 until a greedy evaluation averages 475")
    config = resolve("robolab/CartPole-v0", "q-learning", seed=args.seed, target_return=475.0)
    result = train_tabular(config, runs_root=out / "runs")
    print(f"wrote {result.run} ({result.episodes} episodes, {result.seconds:.1f} s)")
    _demo_show_run(result.run, out, "cartpole_q_learning", args.seed)

    _log("demo: PPO (stable-baselines3) on robolab/CartPole-v0 until an evaluation averages 475")
    from robolab.training.deep.run import resolve_deep, train_deep

    deep = train_deep(
        resolve_deep(
            "robolab/CartPole-v0",
            "ppo",
            seed=args.seed,
            overrides={"target_return": 475.0, "eval_freq": 2500},
        ),
        runs_root=out / "runs",
    )
    print(f"wrote {deep.run} ({deep.timesteps} timesteps, {deep.seconds:.1f} s)")
    _demo_show_run(deep.run, out, "cartpole_ppo", args.seed)

    _log("demo: a Kalman filter's estimate drawn beside the true pole (encoder noise x25)")
    from robolab.estimation.video import record_estimate_video

    video = record_estimate_video(
        out / "cartpole_kalman.mp4", "kf", steps=400, seed=args.seed, noise_scale=25.0
    )
    print(
        f"wrote {video['path']} (balanced: {video['balanced']}, angle RMSE {video['rmse'][1]:.4f} rad)"
    )

    _log("demo: estimators compared on the cart-pole, LQR acting on each estimate")
    from robolab.estimation.compare import compare

    comparison = compare(
        "robolab/CartPoleContinuous-v0",
        "kf,ukf,lmmse,fd",
        runs=20,
        steps=300,
        mode="closed-loop",
        seed=args.seed,
        # In closed loop a window of past controls feeds lmmse its own past estimates and
        # destabilises it (measured: 1 of 20 runs balanced); readings alone: 20 of 20.
        lmmse_controls=False,
        progress=_log,
    )
    files = comparison.write(out / "estimate")
    print(comparison.table())
    print(f"wrote {out / 'estimate'} ({', '.join(p.name for p in files.values())})")

    _log("demo: the 10-armed bandit testbed (2000 runs x 1000 plays)")
    figure = plot_testbed(
        run_testbed(seed=args.seed), out / "bandits.png", title="10-armed testbed, 2000 runs"
    )
    print(f"wrote {figure}")
    return 0


def _add_json(p: argparse.ArgumentParser, help: str = "print one JSON object") -> None:
    p.add_argument("--json", action="store_true", help=help)


def _add_team_overrides(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "overrides",
        nargs="*",
        metavar="env_kwargs.NAME=VALUE",
        help="team env settings, e.g. env_kwargs.robots=2 (robolab/TeamCleaner-v0)",
    )


def _add_episode_seed(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (then +1 each)")


def _add_trust(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--trust-pickles",
        action="store_true",
        help="also read SB3's pickled files (best_model.zip, *.pkl) and any env_wrapper or "
        "class a run names: loading them runs the run's code, so only for runs you trust "
        "(by default a run is read from its code-free policy: training/deep/safe_policy.py)",
    )


def _add_final(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--final",
        action="store_true",
        help="a run's last policy (q_table.npz / model.zip) instead of its best by evaluation",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robolab",
        description="robolab: MuJoCo robots as Gymnasium environments for robot learning.",
    )
    parser.add_argument("--version", action="version", version=f"robolab {robolab.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("envs", help="list the registered environments and their spaces")
    _add_json(p)
    p.set_defaults(func=cmd_envs)

    p = sub.add_parser("train", help="train a learner headless into a run directory")
    p.add_argument("--env", default=None, help="environment id, e.g. robolab/CartPole-v0")
    p.add_argument(
        "--algo",
        default=None,
        help="tabular: q-learning, sarsa, expected-sarsa, n-step-sarsa, mc, mc-off-policy; "
        "deep: ppo, a2c, dqn, sac, td3",
    )
    p.add_argument(
        "--episodes", type=int, default=None, help="tabular: episodes (default: the config's)"
    )
    p.add_argument(
        "--timesteps", type=int, default=None, help="deep: timesteps (default: the config's)"
    )
    p.add_argument(
        "--resume",
        default=None,
        metavar="RUN",
        help="continue a run (tabular or deep) from its newest intact checkpoint; a deep "
        "run resumes from SB3's pickled files (model, replay buffer, statistics), which runs "
        "the run's code: resume only your own runs or ones you trust",
    )
    p.add_argument("--seed", type=int, default=None, help="seed (default 0)")
    p.add_argument("--config", default=None, help="YAML file of settings")
    p.add_argument("--runs", default="runs", help="where run directories go")
    _add_json(p, "print one JSON object (no progress bar)")
    p.add_argument("--report", action="store_true", help="write the run's report.html at the end")
    _add_trust(p)
    p.add_argument(
        "overrides",
        nargs="*",
        metavar="key=value",
        help="settings, e.g. alpha=0.5 env_kwargs.layout=seed-room-b",
    )
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="mean +- std return and success rate of a policy")
    p.add_argument("policy", help="a run directory, a q_table.npz, or a built-in policy")
    p.add_argument("--env", default=None, help="environment id (for built-in policies)")
    p.add_argument(
        "--layout",
        default=None,
        help="evaluate a cleaner (run or built-in) on this room: coverage, time to the goal, "
        "collisions/min, against the exact and boustrophedon followers",
    )
    p.add_argument("--episodes", type=int, default=100)
    _add_team_overrides(p)
    _add_episode_seed(p)
    _add_final(p)
    _add_trust(p)
    _add_json(p)
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("render", help="record episodes of a policy to a video (MP4 or GIF)")
    p.add_argument(
        "--env", default=None, help="environment id (default: the run's, or robolab/CartPole-v0)"
    )
    p.add_argument(
        "--policy",
        default="random",
        help="a run directory, or a built-in: random, lqr (cart-pole), boustrophedon, exact, bounce (cleaner)",
    )
    p.add_argument("--episodes", type=int, default=1, help="episodes to record")
    _add_episode_seed(p)
    p.add_argument("--out", default="runs/render/video.mp4", help="output file, .mp4 or .gif")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--camera", default=None, help="camera name or index (default: the env's)")
    p.add_argument("--layout", default=None, help="room layout for the cleaner and grid envs")
    p.add_argument("--max-steps", type=int, default=None, help="end each episode after N steps")
    p.add_argument("--depth", action="store_true", help="record the depth image instead")
    p.add_argument("--no-overlay", action="store_true", help="no step/return text on frames")
    _add_team_overrides(p)
    _add_final(p)
    _add_trust(p)
    _add_json(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("estimate", help="compare state estimators on the cart-pole (Monte Carlo)")
    p.add_argument("--env", default="robolab/CartPoleContinuous-v0", help="a cart-pole id")
    p.add_argument(
        "--estimators",
        default=None,
        help="comma-separated: fd, kf, sskf, ekf, ukf, lmmse on the cart-pole (default "
        "kf,ukf,lmmse,fd); dr, ekf, ukf on robolab/Cleaner-v0 (default all three)",
    )
    p.add_argument("--runs", type=int, default=50, help="Monte Carlo runs")
    p.add_argument("--steps", type=int, default=500, help="control steps per run")
    p.add_argument("--noise-scale", type=float, default=1.0, help="factor on the MJCF sensor noise")
    p.add_argument(
        "--mode",
        default="open-loop",
        choices=ESTIMATE_MODES,
        help="open-loop (LQR on the truth) or closed-loop (LQR on each estimate)",
    )
    p.add_argument(
        "--sigma-force",
        type=float,
        default=None,
        help="force disturbance std (N; default: robolab.estimation.models.DEFAULT_SIGMA_FORCE)",
    )
    p.add_argument(
        "--lmmse-no-controls",
        action="store_true",
        help="lmmse sees only readings (stable in closed loop)",
    )
    p.add_argument("--layout", default="seed-room-a", help="room layout (robolab/Cleaner-v0)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/estimate", help="directory for the CSV, JSON and plots")
    _add_json(p)
    p.set_defaults(func=cmd_estimate)

    p = sub.add_parser("plan", help="exact minimum covering walk of a room, and boustrophedon")
    p.add_argument(
        "--layout",
        default="seed-room-a",
        help="built-in name, map file, map text, or a generated room: random, random-WxH",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of a generated room")
    p.add_argument("--time-limit", type=float, default=60.0, help="seconds for the exact solver")
    p.add_argument(
        "--robots",
        type=int,
        default=None,
        help="plan for a team of 1 to 4 robots: the k walks of least makespan",
    )
    _add_json(p)
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser(
        "analyze", help="the Markov chain of a policy on GridRoom: moves to finish, steady state"
    )
    p.add_argument(
        "--policy", required=True, help="a GridRoom tabular run (or its .npz) or 'random'"
    )
    p.add_argument(
        "--layout", default=None, help="the room of a built-in policy (default seed-room-a)"
    )
    p.add_argument(
        "--task", default=None, choices=("coverage", "goal"), help="of that room (default coverage)"
    )
    p.add_argument("--push-prob", type=float, default=None, help="of that room (default 0.5)")
    p.add_argument("--sensing-error", type=float, default=None, help="of that room (default 0)")
    p.add_argument(
        "--max-episode-steps", type=int, default=None, help="the time limit (default: the env's)"
    )
    p.add_argument(
        "--max-states", type=int, default=None, help="refuse larger chains (default 500000)"
    )
    p.add_argument(
        "--horizon", type=int, default=None, help="P(T = k) up to k = this (default 1000)"
    )
    _add_final(p)
    _add_json(p)
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser(
        "sweep", help="train the product of envs, algos, seeds and settings (local or Ray)"
    )
    p.add_argument(
        "spec",
        help="a YAML spec: env, algo, seeds, overrides (lists are axes), or estimate "
        "(robolab estimate settings) and seeds",
    )
    p.add_argument(
        "--out",
        default=None,
        help="sweep directory (default runs/sweeps/<spec name>); rerun resumes",
    )
    p.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: the cores)"
    )
    p.add_argument(
        "--address", default=None, metavar="HOST:PORT", help="run the trials on this Ray cluster"
    )
    p.add_argument(
        "--report", action="store_true", help="write DIR/report.html (robolab report) at the end"
    )
    _add_json(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser(
        "compare", help="statistics across seeds (rliable): IQM, intervals, P(improvement)"
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="sweep, run or 'estimate' directories")
    p.add_argument(
        "--by",
        action="append",
        metavar="KEY",
        help="group by this setting (repeatable), e.g. alpha, env_kwargs.layout; default env and algo",
    )
    p.add_argument(
        "--score",
        default="return",
        choices=("return", "coverage", "success"),
        help="what a run is scored by: its evaluation's return, coverage or success rate",
    )
    p.add_argument(
        "--best", action="store_true", help="score a run by its best evaluation, not its last"
    )
    p.add_argument(
        "--target",
        type=float,
        default=None,
        help="optimality gap threshold and level for steps to target (default: the runs' target_return)",
    )
    p.add_argument(
        "--component", default=None, help="estimators: the RMSE component (default the first)"
    )
    # robolab.training.experiments.stats.REPS and POI_REPS, spelt out so that building the parser imports no rliable
    p.add_argument(
        "--reps",
        type=int,
        default=1000,
        help="bootstrap resamples per aggregate interval (100 up to what memory holds)",
    )
    p.add_argument(
        "--poi-reps",
        type=int,
        default=None,
        help="bootstrap resamples per probability of improvement (default: reps, at most 1000)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    p.add_argument(
        "--skip-bad",
        action="store_true",
        help="leave out the runs that cannot be scored (a damaged or missing eval.csv or "
        "config.yaml, a copy of another run...), each listed on stderr, instead of stopping",
    )
    p.add_argument(
        "--normalize",
        choices=("min-max",),
        default=None,
        help="pool envs as rliable's tasks, each env's scores mapped to (x - low) / (high - "
        "low), low and high its runs' lowest and highest (without it a group never mixes "
        "envs); --target is then on that scale",
    )
    p.add_argument(
        "--normalize-range",
        action="append",
        metavar="ENV=LOW:HIGH",
        help="with --normalize: this env's low and high (e.g. a random policy's score and "
        "the best possible) instead of its runs' (repeatable)",
    )
    p.add_argument(
        "--plots",
        default="aggregates,profiles,curves",
        help="comma-separated plots to write: aggregates, profiles, curves (the learning "
        "curves' bootstrap is skipped without it), or none",
    )
    p.add_argument(
        "--out", default=None, help="where compare.json, .csv and plots go (default DIR)"
    )
    _add_json(p)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("report", help="one self-contained HTML page for a run, sweep or comparison")
    p.add_argument(
        "path", help="a run directory, a sweep directory or a 'robolab estimate' directory"
    )
    p.add_argument("--out", default=None, help="the HTML file (default PATH/report.html)")
    p.add_argument(
        "--no-video", action="store_true", help="do not record a video if the run has none"
    )
    _add_trust(p)
    p.set_defaults(func=cmd_report)

    p = sub.add_parser(
        "export",
        help="write a deep run's code-free policy from its SB3 files (runs their code: only "
        "for runs you trust)",
    )
    p.add_argument("run", help="a deep run directory")
    p.add_argument(
        "--which",
        default="all",
        choices=("best", "final", "all"),
        help="best_model.zip, model.zip, or both and every intact checkpoint (default)",
    )
    _add_json(p)
    p.set_defaults(func=cmd_export)

    p = sub.add_parser(
        "demo", help="what 'make demo' runs: videos, a Q-learning run and the bandit testbed"
    )
    p.add_argument("--out", default="runs/demo", help="directory for the demo's files")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_demo)
    return parser


def _library_errors() -> tuple[tuple[type[BaseException], str], ...]:
    """Errors that bad input (files, arguments) raises from the libraries robolab builds on,
    each with the words that say what kind of input was bad. Bugs (AttributeError, TypeError,
    KeyError in our code) are not among them and stay loud."""
    import pickle
    import zipfile

    import gymnasium
    import yaml

    return (
        (gymnasium.error.Error, ""),
        (yaml.YAMLError, "not valid YAML: "),
        (zipfile.BadZipFile, "a damaged or incomplete zip file (model.zip?): "),
        (EOFError, "a file ended too early (damaged or incomplete?): "),
        (pickle.UnpicklingError, "a damaged file (it could not be unpickled): "),
    )


def _os_error_text(err: BaseException) -> str:
    """An error's line; an OSError's as "FILE: what" (a full disk's message names the
    directory itself), not Python's "[Errno N] what: 'FILE'"."""
    if isinstance(err, OSError) and err.strerror:
        if err.filename is None:
            return err.strerror
        also = "" if err.filename2 is None else f" -> {err.filename2}"
        return f"{err.filename}{also}: {err.strerror}"
    return str(err)


def _library_line(err: BaseException) -> str:
    """A library error in one line; a YAML error with the file (when the parser read one),
    the line and the column, without the parser's excerpt of the text."""
    import yaml

    if isinstance(err, yaml.YAMLError):
        from robolab.training.runs import yaml_reason

        name = str(getattr(getattr(err, "problem_mark", None), "name", "") or "")
        return ("" if name.startswith("<") or not name else f"{name}: ") + yaml_reason(err)
    return _one_line(err)


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text or type(err).__name__


def run_json(*argv: str) -> dict[str, Any]:
    """``robolab ARGV --json`` in this process, and the one JSON object it prints: how the
    benchmarks measure what a user gets. A command that fails raises RuntimeError."""
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main([*argv, "--json"])
    if code != 0:
        raise RuntimeError(f"robolab {' '.join(argv)} exited with {code}")
    return json.loads(out.getvalue())


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    # key=value settings may come between options (``--env E env_kwargs.robots=2 --algo ppo
    # n_timesteps=2000``): argparse takes only the first run of them as the positional.
    settings = [a for a in extra if "=" in a and not a.startswith("-")]
    if settings and isinstance(getattr(args, "overrides", None), list):
        args.overrides += settings
        extra = [a for a in extra if a not in settings]
    if extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    library = _library_errors()
    try:
        with sigterm_as_interrupt():
            return int(args.func(args) or 0)
    except CLIError as err:
        print(f"robolab {args.command}: error: {err}", file=sys.stderr)
        return 2
    except (ValueError, RuntimeError, OSError) as err:
        print(f"robolab {args.command}: error: {_os_error_text(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        how = "terminated" if isinstance(err, Terminated) else "interrupted"
        print(f"robolab {args.command}: {how}; files written so far are kept", file=sys.stderr)
        return 143 if isinstance(err, Terminated) else 130
    except tuple(kind for kind, _ in library) as err:
        what = next(words for kind, words in library if isinstance(err, kind))
        print(f"robolab {args.command}: error: {what}{_library_line(err)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
