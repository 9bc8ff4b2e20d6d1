"""Env wrappers named in a run's config: RL Zoo's ``env_wrapper`` hyperparameter.

A run may name Gymnasium wrappers to put around its env, applied innermost first right
after ``gymnasium.make`` (before the tabular discretisation), so that ``robolab evaluate
RUN`` rebuilds the same env from the run's ``config.yaml``. The names are resolved by
importlib when the env is built, so training does not import the package that holds them
(``estimation.observe``: a policy that sees estimates; DESIGN.md's import rule).

A spec is, as in ``rl_zoo3.utils.get_wrapper_class``:

* ``None``: no wrapper;
* ``"module:Class"`` or ``"module.Class"`` (any callable ``env -> env``);
* ``{"module:Class": {keyword: value, ...}}``: with keyword arguments;
* a list of those, applied in order (the first innermost).

For example ``robolab train --env robolab/CartPole-v0 --algo q-learning
env_wrapper=estimation.observe:KalmanObservation``, or in a config file::

    env_wrapper:
      - estimation.observe:CartPoleEstimate: {observe: raw, noise_scale: 2.0}
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

import gymnasium as gym

from robolab.checks import accepted_arguments, check_kwargs

__all__ = ["import_named", "resolve_wrapper"]

Wrap = Callable[[gym.Env], gym.Env]


def import_named(name: str, setting: str = "env_wrapper") -> Callable[..., Any]:
    """The class or function named ``"module:Class"`` or ``"module.Class"`` in a config;
    ValueError naming ``setting`` if it cannot be imported."""
    if ":" in name:
        module_name, _, attr = name.partition(":")
    else:
        module_name, _, attr = name.rpartition(".")
    if not module_name or not attr:
        raise ValueError(
            f"{setting} {name!r} must name a class as 'module:Class' or 'module.Class', "
            "e.g. estimation.observe:KalmanObservation"
        )
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"{setting} {name!r}: cannot import {module_name!r} ({err})") from None
    target = module
    for part in attr.split("."):
        try:
            target = getattr(target, part)
        except AttributeError:
            raise ValueError(f"{setting} {name!r}: {module_name} has no {attr!r}") from None
    if not callable(target):
        raise ValueError(f"{setting} {name!r} is not a class or function")
    return target


def _first_argument(target: Callable[..., Any]) -> tuple[str, ...]:
    names = accepted_arguments(target)
    return tuple(names[:1]) if names else ()


def resolve_wrapper(spec: Any) -> Wrap | None:
    """The function ``env -> wrapped env`` of an ``env_wrapper`` spec (None for none).

    Every name is imported and every keyword checked against it here, so a bad spec fails
    before anything trains, with a ValueError naming it.
    """
    if spec is None:
        return None
    items = spec if isinstance(spec, list) else [spec]
    steps: list[tuple[Callable[..., gym.Env], dict[str, Any]]] = []
    for item in items:
        if isinstance(item, dict):
            if len(item) != 1:
                raise ValueError(
                    f"env_wrapper entry {item!r} must map one wrapper name to its keyword "
                    "arguments, e.g. {'estimation.observe:CartPoleEstimate': {'observe': 'raw'}}"
                )
            ((name, kwargs),) = item.items()
            kwargs = {} if kwargs is None else kwargs
            if not isinstance(kwargs, dict):
                raise ValueError(
                    f"env_wrapper {name!r}: its keyword arguments must be a mapping, got {kwargs!r}"
                )
        elif isinstance(item, str):
            name, kwargs = item, {}
        else:
            raise ValueError(
                f"env_wrapper must be a 'module:Class' name, a {{name: kwargs}} mapping or a "
                f"list of them, got {item!r}"
            )
        target = import_named(str(name))
        # The keywords here, before anything trains (the first argument is the env).
        check_kwargs(target, kwargs, f"env_wrapper {name}", _first_argument(target))
        steps.append((target, dict(kwargs)))

    def wrap(env: gym.Env) -> gym.Env:
        for cls, kwargs in steps:
            try:
                env = cls(env, **kwargs)
            except (TypeError, gym.error.Error) as err:  # bad keywords, gymnasium's own checks
                raise ValueError(f"env_wrapper {cls.__name__}: {err}") from None
        return env

    return wrap
