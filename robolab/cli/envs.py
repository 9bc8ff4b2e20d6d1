"""``robolab envs``: every id robolab registers, with its spaces, time limit and control step."""

from __future__ import annotations

import argparse
import json

from robolab.cli.common import add_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("envs", help="list the registered environments and their spaces")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from robolab.team import describe_envs

    rows = describe_envs()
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
