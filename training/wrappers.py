"""Env wrappers named in a run's config: RL Zoo's ``env_wrapper`` hyperparameter.

A run may name Gymnasium wrappers to put around its env, applied innermost first right
after ``gymnasium.make`` (before the tabular discretisation), so that ``robolab evaluate
RUN`` rebuilds the same env from the run's ``config.yaml``. The names are resolved by
importlib when the env is built, so training does not import the package that holds them
(``robolab.estimation.observe``: a policy that sees estimates; DESIGN.md's import rule).

A spec is, as in ``rl_zoo3.utils.get_wrapper_class``:

* ``None``: no wrapper;
* ``"module:Class"`` or ``"module.Class"`` (any callable ``env -> env``);
* ``{"module:Class": {keyword: value, ...}}``: with keyword arguments;
* a list of those, applied in order (the first innermost).

For example ``robolab train --env robolab/CartPole-v0 --algo q-learning
env_wrapper=robolab.estimation.observe:KalmanObservation``, or in a config file::

    env_wrapper:
      - robolab.estimation.observe:CartPoleEstimate: {observe: raw, noise_scale: 2.0}
"""

from __future__ import annotations

import importlib
import types
from collections.abc import Callable
from typing import Any

import gymnasium as gym

from robolab.checks import accepted_arguments, check_kwargs

__all__ = [
    "MOVED_MODULES",
    "TRUSTED_ROOTS",
    "UntrustedCode",
    "current_module",
    "import_named",
    "resolve_wrapper",
]

Wrap = Callable[[gym.Env], gym.Env]

# The packages whose code a run from someone else may name (env_wrapper,
# features_extractor_class): robolab's own and the libraries it builds on.
TRUSTED_ROOTS = ("robolab", "gymnasium", "stable_baselines3")

# Module names of configs written when robolab's learning and estimation code were the
# top-level packages ``training`` and ``estimation``: each still names the module it became,
# for one release (robolab 0.2), so that those runs and configs keep loading.
MOVED_MODULES = {
    "training.tabular": "robolab.training.tabular.agents",
    "training.dyna": "robolab.training.tabular.dyna",
    "training.discretize": "robolab.training.tabular.discretize",
    "training.exploration": "robolab.training.tabular.exploration",
    "training.train": "robolab.training.tabular.loop",
    "training.team_tabular": "robolab.training.tabular.team",
    "training.deep": "robolab.training.deep.run",
    "training.safe_policy": "robolab.training.deep.safe_policy",
    "training.extractors": "robolab.training.deep.extractors",
    "training.sweep": "robolab.training.experiments.sweep",
    "training.estimate_sweep": "robolab.training.experiments.estimate_sweep",
    "training.stats": "robolab.training.experiments.stats",
    "training.compare_plots": "robolab.training.experiments.compare_plots",
    "training.report": "robolab.training.experiments.report",
}


def current_module(module: str) -> str:
    """The module a config's module name means today: a name of :data:`MOVED_MODULES`, or a
    module of the old top-level ``training`` and ``estimation``, under ``robolab.``."""
    if module in MOVED_MODULES:
        return MOVED_MODULES[module]
    if module.split(".")[0] in ("training", "estimation"):
        return f"robolab.{module}"
    return module


class UntrustedCode(ValueError):
    """A file or setting of a run not trusted by the reader would run code outside the
    packages it may use (or unpickle a file)."""


def _within(module: str, roots: tuple[str, ...]) -> bool:
    return any(module == root or module.startswith(root + ".") for root in roots)


def import_named(
    name: str,
    setting: str = "env_wrapper",
    *,
    trusted: bool = True,
    roots: tuple[str, ...] = TRUSTED_ROOTS,
    base: type | tuple[type, ...] | None = None,
) -> Callable[..., Any]:
    """The class or function named ``"module:Class"`` or ``"module.Class"`` in a config;
    ValueError naming ``setting`` if it cannot be imported.

    Not ``trusted`` (a run from someone else), the name must be a class or function defined
    in one of ``roots`` (checked before anything is imported), reached without passing
    through another module (``robolab.fileio:os.system`` is refused), and a subclass of
    ``base`` if given; anything else is :class:`UntrustedCode`.
    """
    if ":" in name:
        module_name, _, attr = name.partition(":")
    else:
        module_name, _, attr = name.rpartition(".")
    if not module_name or not attr:
        raise ValueError(
            f"{setting} {name!r} must name a class as 'module:Class' or 'module.Class', "
            "e.g. robolab.estimation.observe:KalmanObservation"
        )
    module_name = current_module(module_name)

    def untrusted(why: str) -> UntrustedCode:
        return UntrustedCode(
            f"{setting} {name!r} {why}; a run from someone else may name only code of "
            f"{', '.join(roots)}: pass --trust-pickles (trust_pickles=True) if you trust it"
        )

    if not trusted and not _within(module_name, roots):
        raise untrusted("is outside those packages")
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
        if not trusted and isinstance(target, types.ModuleType):
            raise untrusted("reaches into another module")
    if not callable(target):
        raise ValueError(f"{setting} {name!r} is not a class or function")
    if not trusted:
        if not _within(str(getattr(target, "__module__", "")), roots):
            raise untrusted(f"is defined in {getattr(target, '__module__', '?')}")
        if base is not None and not (isinstance(target, type) and issubclass(target, base)):
            kinds = base if isinstance(base, tuple) else (base,)
            raise untrusted(f"is not a {' or '.join(k.__name__ for k in kinds)}")
    return target


def _first_argument(target: Callable[..., Any]) -> tuple[str, ...]:
    names = accepted_arguments(target)
    return tuple(names[:1]) if names else ()


def resolve_wrapper(spec: Any, *, trusted: bool = True) -> Wrap | None:
    """The function ``env -> wrapped env`` of an ``env_wrapper`` spec (None for none).

    Every name is imported and every keyword checked against it here, so a bad spec fails
    before anything trains, with a ValueError naming it. Not ``trusted`` (reading a run from
    someone else), every wrapper must be a ``gym.Wrapper`` of :data:`TRUSTED_ROOTS`
    (:func:`import_named`).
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
                    "arguments, e.g. {'robolab.estimation.observe:CartPoleEstimate': {'observe': 'raw'}}"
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
        base = None if trusted else gym.Wrapper
        target = import_named(str(name), trusted=trusted, base=base)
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
