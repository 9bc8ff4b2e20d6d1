"""``robolab pretrained``: the policies robolab ships, by the name every command takes
(``pretrained:NAME``)."""

from __future__ import annotations

import argparse
import json

from robolab.cli.common import add_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pretrained", help="list the shipped policies (robolab evaluate pretrained:NAME ...)"
    )
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from robolab.training import runs

    rows = []
    for name, folder in runs.shipped_policies().items():
        config = runs.load_config(folder)
        readme = folder / "README.md"
        title = readme.read_text().splitlines()[0].lstrip("# ").strip() if readme.is_file() else ""
        rows.append(
            {
                "name": f"{runs.PRETRAINED}{name}",
                "env": config["env"],
                "algo": config["algo"],
                "about": title,
                "path": str(folder),
            }
        )
    if args.json:
        print(json.dumps({"pretrained": rows}))
        return 0
    if not rows:
        print("robolab ships no policies in this install")
    for row in rows:
        print(f"{row['name']}: {row['algo']} on {row['env']}: {row['about']}")
    return 0
