"""``robolab demo``: what ``make demo`` runs: videos of the built-in and shipped policies, a
Q-learning and a PPO run with their curves and videos, a Kalman filter's estimate, the
estimators compared, and the bandit testbed."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from robolab.cli.common import check_seed, log
from robolab.cli.render import record

DEMO_VIDEOS = (
    ("robolab/CartPole-v0", "lqr", "cartpole_lqr.mp4"),
    ("robolab/CartPole-v0", "random", "cartpole_random.mp4"),
    ("robolab/Cleaner-v0", "exact", "cleaner_exact.mp4"),
)
# The shipped learned cleaner on a room it never saw in training.
LEARNED = ("pretrained:cleaner", "seed-office", "cleaner_learned_office.mp4")
FRAME = {"width": 640, "height": 480}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo", help="what 'make demo' runs: videos, a Q-learning run and the bandit testbed"
    )
    p.add_argument("--out", default="runs/demo", help="directory for the demo's files")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=run)


def _show_run(run: Path, out: Path, name: str, seed: int) -> None:
    """Copy a run's learning curve to ``out/<name>_curve.png`` and record its policy."""
    curve = out / f"{name}_curve.png"
    shutil.copyfile(run / "learning_curve.png", curve)
    stats = record(str(run), out / f"{name}.mp4", seed=seed, **FRAME)
    print(f"wrote {curve} and {stats['path']} (return {stats['returns'][0]:.0f})")


def run(args: argparse.Namespace) -> int:
    from robolab.fileio import check_output

    check_output(args.out, "directory")
    from robolab.training.bandits import plot_testbed, run_testbed
    from robolab.training.train import train

    check_seed(args.seed)
    out = Path(args.out)
    for env_id, policy, name in DEMO_VIDEOS:
        path = out / name
        log(f"demo: {policy} policy on {env_id} -> {path}")
        stats = record(policy, path, env_id=env_id, seed=args.seed, **FRAME)
        print(f"wrote {stats['path']} ({stats['frames']} frames, return {stats['returns'][0]:.1f})")

    policy, layout, name = LEARNED
    path = out / name
    log(f"demo: the learned cleaner ({policy}, trained on generated rooms) on {layout} -> {path}")
    stats = record(policy, path, layout=layout, seed=args.seed, **FRAME)
    print(f"wrote {stats['path']} ({stats['frames']} frames, return {stats['returns'][0]:.1f})")

    log("demo: Q-learning on robolab/CartPole-v0 until a greedy evaluation averages 475")
    runs = out / "runs"
    tabular = train(
        "robolab/CartPole-v0",
        "q-learning",
        seed=args.seed,
        overrides={"target_return": 475.0},
        runs_root=runs,
    )
    print(tabular.text())
    _show_run(tabular.run, out, "cartpole_q_learning", args.seed)

    log("demo: PPO (stable-baselines3) on robolab/CartPole-v0 until an evaluation averages 475")
    deep = train(
        "robolab/CartPole-v0",
        "ppo",
        seed=args.seed,
        overrides={"target_return": 475.0, "eval_freq": 2500},
        runs_root=runs,
    )
    print(deep.text())
    _show_run(deep.run, out, "cartpole_ppo", args.seed)

    log("demo: a Kalman filter's estimate drawn beside the true pole (encoder noise x25)")
    from robolab.estimation.video import record_estimate_video

    video = record_estimate_video(
        out / "cartpole_kalman.mp4", "kf", steps=400, seed=args.seed, noise_scale=25.0
    )
    print(
        f"wrote {video['path']} (balanced: {video['balanced']}, angle RMSE {video['rmse'][1]:.4f} rad)"
    )

    log("demo: estimators compared on the cart-pole, LQR acting on each estimate")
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
        progress=log,
    )
    files = comparison.write(out / "estimate")
    print(comparison.table())
    print(f"wrote {out / 'estimate'} ({', '.join(p.name for p in files.values())})")

    log("demo: the 10-armed bandit testbed (2000 runs x 1000 plays)")
    figure = plot_testbed(
        run_testbed(seed=args.seed), out / "bandits.png", title="10-armed testbed, 2000 runs"
    )
    print(f"wrote {figure}")
    return 0
