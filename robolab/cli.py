"""The ``robolab`` command.

Subcommands: ``envs`` (list the environments), ``render`` (record episodes of a policy to a
video), ``plan`` (exact and boustrophedon coverage walks of a room), ``demo`` (what
``make demo`` runs). Later issues add ``train``, ``evaluate``, ``estimate`` and ``bench``. Figures go to stdout (``--json``: one JSON object);
progress and logs go to stderr. This is the one module of ``robolab`` that may import
``training`` and ``estimation``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import robolab


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def make_env(env_id: str, **kwargs: Any):
    """``gymnasium.make`` with an error that lists robolab's ids when the id is unknown."""
    import gymnasium as gym

    if env_id not in gym.registry:
        known = ", ".join(robolab.ENV_IDS)
        raise CLIError(f"unknown env {env_id!r}; robolab's envs are: {known}")
    try:
        return gym.make(env_id, **kwargs)
    except TypeError as err:
        raise CLIError(f"{env_id}: {err}") from err


def _space(space: Any) -> str:
    import gymnasium as gym

    if isinstance(space, gym.spaces.Discrete):
        return f"Discrete({space.n})"
    if isinstance(space, gym.spaces.Box):
        return f"Box{space.shape} {space.dtype}"
    return str(space)


def cmd_envs(args: argparse.Namespace) -> int:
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
    if args.json:
        print(json.dumps({"envs": rows}))
        return 0
    width = max(len(r["id"]) for r in rows)
    print(f"{'id':<{width}}  {'observation':<22} {'action':<22} steps  dt")
    for r in rows:
        print(
            f"{r['id']:<{width}}  {r['observation_space']:<22} {r['action_space']:<22} "
            f"{r['max_episode_steps']:<6} {r['control_dt']:.3f}"
        )
    return 0


def _constructor_arguments(env_id: str) -> set[str]:
    """The keyword arguments an env id's class takes."""
    import inspect

    import gymnasium as gym

    if env_id not in gym.registry:
        raise CLIError(f"unknown env {env_id!r}; robolab's envs are: {', '.join(robolab.ENV_IDS)}")
    entry = gym.registry[env_id].entry_point
    if isinstance(entry, str):
        module, _, name = entry.partition(":")
        entry = getattr(__import__(module, fromlist=[name]), name)
    return set(inspect.signature(entry).parameters)


def _load_policy(name: str, env: Any, seed: int | None):
    from robolab.controllers import BUILTIN_POLICIES, builtin_policy

    if name not in BUILTIN_POLICIES:
        raise CLIError(f"unknown policy {name!r}; built-in policies: {', '.join(BUILTIN_POLICIES)}")
    return builtin_policy(name, env, seed)


def render_video(
    env_id: str,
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
) -> dict[str, Any]:
    from robolab.render import record_episodes

    kwargs: dict[str, Any] = {"render_mode": "depth_array" if depth else "rgb_array"}
    accepted = _constructor_arguments(env_id)
    for name, value in (("width", width), ("height", height), ("layout", layout)):
        if name in accepted and value is not None:
            kwargs[name] = value
    if camera is not None:
        if "camera" not in accepted:
            raise CLIError(f"{env_id} has no cameras to choose from; drop --camera")
        kwargs["camera"] = int(camera) if camera.lstrip("-").isdigit() else camera
    if layout is not None and "layout" not in accepted:
        raise CLIError(f"{env_id} takes no layout; drop --layout")
    env = make_env(env_id, **kwargs)
    try:
        policy = _load_policy(policy_name, env, seed)
        stats = record_episodes(
            env,
            policy,
            out,
            episodes=episodes,
            seed=seed,
            overlay=overlay,
            label=policy_name,
            max_steps=max_steps,
        )
    finally:
        env.close()
    return {"env": env_id, "policy": policy_name, "seed": seed, **stats}


def cmd_render(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise CLIError(f"--episodes must be >= 1, got {args.episodes}")
    if args.max_steps is not None and args.max_steps < 1:
        raise CLIError(f"--max-steps must be >= 1, got {args.max_steps}")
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
    )
    if args.json:
        print(json.dumps(stats))
    else:
        returns = ", ".join(f"{r:.1f}" for r in stats["returns"])
        print(f"wrote {stats['path']} ({stats['frames']} frames; returns: {returns})")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from robolab import planning
    from robolab.layouts import get_layout

    layout = get_layout(args.layout)
    result: dict[str, Any] = {"layout": layout.name, "free_tiles": len(layout.free_tiles)}
    calm = layout.without_push_tiles()
    if layout.has_push_tiles:
        _log(f"plan: {layout.name} has push tiles; planning the same room without them")
        result["planned_without_push_tiles"] = True
    exact = planning.exact_coverage(calm, time_limit=args.time_limit)
    sweep = planning.boustrophedon(calm)
    result["exact"] = exact.to_dict()
    result["boustrophedon"] = sweep.to_dict()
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
    print()
    print(f"boustrophedon: {sweep.moves} moves ({sweep.moves / exact.moves:.2f}x the optimum)")
    if "maze" in result:
        maze = result["maze"]
        print(
            f"maze: entry->exit {maze['entry_to_exit_moves']} moves, exit->entry "
            f"{maze['exit_to_entry_moves']} moves, mean {maze['mean_moves']:.1f}"
        )
    return 0


DEMO_VIDEOS = (
    ("robolab/CartPole-v0", "lqr", "cartpole_lqr.mp4"),
    ("robolab/CartPole-v0", "random", "cartpole_random.mp4"),
    ("robolab/Cleaner-v0", "exact", "cleaner_exact.mp4"),
)


def cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    for env_id, policy, name in DEMO_VIDEOS:
        path = out / name
        _log(f"demo: {policy} policy on {env_id} -> {path}")
        stats = render_video(
            env_id, policy, path, episodes=1, seed=args.seed, width=640, height=480, camera=None
        )
        print(f"wrote {stats['path']} ({stats['frames']} frames, return {stats['returns'][0]:.1f})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robolab",
        description="robolab: MuJoCo robots as Gymnasium environments for robot learning.",
    )
    parser.add_argument("--version", action="version", version=f"robolab {robolab.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("envs", help="list the registered environments and their spaces")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_envs)

    p = sub.add_parser("render", help="record episodes of a policy to a video (MP4 or GIF)")
    p.add_argument("--env", default="robolab/CartPole-v0", help="environment id")
    p.add_argument(
        "--policy",
        default="random",
        help="built-in policy: random, lqr (cart-pole), boustrophedon, exact, bounce (cleaner)",
    )
    p.add_argument("--episodes", type=int, default=1, help="episodes to record")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (then +1 each)")
    p.add_argument("--out", default="runs/render/video.mp4", help="output file, .mp4 or .gif")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--camera", default=None, help="camera name or index (default: the env's)")
    p.add_argument("--layout", default=None, help="room layout for the cleaner and grid envs")
    p.add_argument("--max-steps", type=int, default=None, help="end each episode after N steps")
    p.add_argument("--depth", action="store_true", help="record the depth image instead")
    p.add_argument("--no-overlay", action="store_true", help="no step/return text on frames")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("plan", help="exact minimum covering walk of a room, and boustrophedon")
    p.add_argument("--layout", default="seed-room-a", help="built-in name, map file or map text")
    p.add_argument("--time-limit", type=float, default=60.0, help="seconds for the exact solver")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("demo", help="what 'make demo' runs: cart-pole and cleaner videos")
    p.add_argument("--out", default="runs/demo", help="directory for the demo's files")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CLIError as err:
        print(f"robolab {args.command}: error: {err}", file=sys.stderr)
        return 2
    except (ValueError, RuntimeError, FileNotFoundError) as err:
        print(f"robolab {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"robolab {args.command}: interrupted; files written so far are kept", file=sys.stderr
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
