"""``robolab plan``: the exact minimum covering walk of a room (or a team's), and boustrophedon."""

from __future__ import annotations

import argparse
import json
from typing import Any

from robolab.cli.common import CLIError, add_json, check_seed, log


def register(sub: argparse._SubParsersAction) -> None:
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
    add_json(p)
    p.set_defaults(func=run)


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


def run(args: argparse.Namespace) -> int:
    from robolab import planning
    from robolab.generate import load_layout

    check_seed(args.seed)
    layout = load_layout(args.layout, seed=args.seed)
    result: dict[str, Any] = {"layout": layout.name, "free_tiles": len(layout.free_tiles)}
    calm = layout.without_push_tiles()
    if layout.has_push_tiles:
        log(f"plan: {layout.name} has push tiles; planning the same room without them")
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
