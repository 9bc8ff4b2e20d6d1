"""Where a ``robolab`` command's CPU time goes, by phase: ``python benchmarks/_phases.py
train --env ... --json`` runs the command in this fresh process and prints, after the
command's own output, one JSON line ``{"phases": {...}, "cpu_seconds": ...}`` on stderr.

Each phase is a few functions wrapped with a process-CPU timer (one pair of clock reads per
call, so the figures are the command's, not a profiler's: cProfile's per-call timer tripled
the CPU of a 20,000-step PPO run here and inflated the Python-heavy env steps most). Time is
exclusive: a phase inside another (an import during an evaluation) counts once, in the
inner one.

* ``imports``: top-level ``import`` statements (``builtins.__import__`` at depth 0);
* ``build``: making the vectorised envs and the model (``robolab.training.deep.run``'s
  ``make_vec`` and ``build_model``);
* ``env_steps``: the training envs' steps (``DummyVecEnv.step_wait`` outside evaluations:
  the envs, their Monitor and resets);
* ``forward``: the policy's forward pass while collecting rollouts (``ActorCriticPolicy.forward``);
* ``gradient_updates``: PPO's update (``PPO.train``);
* ``evaluations``: the periodic evaluations (SB3's ``evaluate_policy`` as ``EvalCallback``
  calls it), their env steps included;
* ``saving``: checkpoints, the best model and the learning curve
  (``robolab.training.deep.run``'s ``save_checkpoint`` and ``save_best``,
  ``robolab.training.runs.plot_learning_curve``);
* ``other``: the rest (rollout bookkeeping, callbacks, the CLI).

``evaluations_count`` is how many evaluations ran.
"""

from __future__ import annotations

import builtins
import functools
import json
import sys
import time
from typing import Any

_now = time.process_time
_totals: dict[str, float] = {}
_stack: list[list[Any]] = []  # [phase, start, time spent in inner phases]
_counts: dict[str, int] = {}


def _enter(phase: str) -> None:
    _stack.append([phase, _now(), 0.0])


def _leave() -> None:
    phase, start, inner = _stack.pop()
    spent = _now() - start
    _totals[phase] = _totals.get(phase, 0.0) + spent - inner
    _counts[phase] = _counts.get(phase, 0) + 1
    if _stack:
        _stack[-1][2] += spent


def _timed(phase: str, fn: Any, within: str | None = None) -> Any:
    """``fn`` timed as ``phase``, except inside phase ``within`` (whose time it stays)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if within is not None and any(frame[0] == within for frame in _stack):
            return fn(*args, **kwargs)
        _enter(phase)
        try:
            return fn(*args, **kwargs)
        finally:
            _leave()

    return wrapper


_import = builtins.__import__
_depth = 0


def _timed_import(*args: Any, **kwargs: Any) -> Any:
    global _depth
    if _depth:
        return _import(*args, **kwargs)
    _depth += 1
    _enter("imports")
    try:
        return _import(*args, **kwargs)
    finally:
        _leave()
        _depth -= 1


def _patch() -> None:
    import stable_baselines3.common.callbacks as callbacks
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.vec_env import DummyVecEnv

    import robolab.training.deep.run as deep
    import robolab.training.runs as runs

    PPO.train = _timed("gradient_updates", PPO.train)
    # The evaluation envs are DummyVecEnvs too: their steps are the evaluations' time.
    DummyVecEnv.step_wait = _timed("env_steps", DummyVecEnv.step_wait, within="evaluations")
    ActorCriticPolicy.forward = _timed("forward", ActorCriticPolicy.forward, within="evaluations")
    callbacks.evaluate_policy = _timed("evaluations", callbacks.evaluate_policy)
    for name in ("make_vec", "build_model"):
        setattr(deep, name, _timed("build", getattr(deep, name)))
    for name in ("save_checkpoint", "save_best"):
        setattr(deep, name, _timed("saving", getattr(deep, name)))
    runs.plot_learning_curve = _timed("saving", runs.plot_learning_curve)


def main(argv: list[str]) -> int:
    if not argv:  # run alone (make bench runs every script): nothing to measure
        print(__doc__.split("\n\n")[0], file=sys.stderr)
        return 0
    start = _now()
    builtins.__import__ = _timed_import
    _patch()
    from robolab.cli import main as robolab_main

    code = robolab_main(argv)
    builtins.__import__ = _import
    total = _now() - start
    phases = {k: round(v, 3) for k, v in sorted(_totals.items(), key=lambda kv: -kv[1])}
    phases["other"] = round(total - sum(_totals.values()), 3)
    print(
        json.dumps(
            {
                "phases": phases,
                "cpu_seconds": round(total, 3),
                "evaluations_count": _counts.get("evaluations", 0),
            }
        ),
        file=sys.stderr,
        flush=True,
    )
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
