"""A deep run's policy in files that cannot carry code: weights, JSON and arrays.

stable-baselines3 saves a model as a zip whose ``data`` holds the spaces and settings as
base64 cloudpickle, and VecNormalize as a pickle: loading either runs whatever code the file
names. A run directory that someone hands over (a paper's artefact, a copied sweep) must not
run code on the machine that evaluates it, so every deep run also writes its policy in this
format, and ``robolab evaluate``, ``render``, ``report`` and ``init_from`` read only it unless
told ``--trust-pickles`` (``trust_pickles=True``).

The format, version 1, of a policy named ``<name>`` in a folder (``best_policy`` beside
``best_model.zip``, ``policy`` beside ``model.zip``, ``<timesteps>_policy`` in a checkpoint):

``<name>.safetensors``
    The SB3 policy's ``state_dict()`` (Hugging Face's safetensors; an entry that is the
    same tensor as an earlier one, such as a features extractor shared by actor and critic,
    is stored once, and ``safetensors.torch.load_model`` ties it again).
``<name>_normalize.npz`` (only when the run normalises observations)
    VecNormalize's observation statistics, plain arrays (read with ``allow_pickle=False``):
    ``mean_<i>`` and ``var_<i>`` for the i-th key of ``normalize.keys`` (``mean_0``,
    ``var_0`` for a non-Dict observation).
``<name>.json``, written last
    ``format`` ("robolab-policy"), ``version`` (1), ``algo`` (ppo, a2c, dqn, sac, td3),
    ``policy`` (the algorithm's policy alias: MlpPolicy, MultiInputPolicy, ...),
    ``observation_space`` and ``action_space`` (SPACE below), ``policy_kwargs`` (what the
    algorithm passed to the policy's constructor besides the spaces and the learning-rate
    schedule: ``net_arch``, ``activation_fn``, ``features_extractor_class`` and its kwargs,
    ``use_sde``, ``optimizer_class``, ...; a class is ``{"$class": "module:QualName"}``, an
    infinite or NaN float ``{"$float": "inf"}``),
    ``deterministic`` (whether the run's evaluations take the most likely action),
    ``exploration_rate`` (DQN's epsilon, used when sampling), ``normalize`` (null, or
    ``keys``: the normalised keys of a Dict observation or null, ``clip_obs``, ``epsilon``),
    ``timesteps``, and ``files`` and ``sha256``: the other files and their SHA-256, as a
    checkpoint manifest (:func:`robolab.training.runs.write_manifest`), so a half-written or mixed
    set is refused.

SPACE is ``{"type": "Box", "dtype", "shape", "low", "high"}`` (``low``/``high`` one number
when every element is the same, else nested lists; ``"inf"``, ``"-inf"`` and ``"nan"`` as
strings so the file stays strict JSON), ``{"type": "Discrete", "n", "start"}``,
``{"type": "MultiDiscrete", "nvec", "dtype", "start"}``, ``{"type": "MultiBinary", "n"}`` or
``{"type": "Dict", "spaces": [[key, SPACE], ...]}`` (in the space's order).

Reading rebuilds the policy with the algorithm's own class (``policy_aliases``) from the
spaces and kwargs, loads the weights with ``strict=True`` and acts with ``policy.predict``, as
``model.predict`` does (DQN's epsilon-greedy sampling included). A class named in the JSON is
imported only from torch.nn and torch.optim (activations, optimisers) or robolab's packages
and stable_baselines3 (features extractors), unless the reader trusts the run.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from robolab.fileio import atomic_path, atomic_write_bytes
from robolab.training import runs
from robolab.training.config import DEEP_ALGOS, deep_algo_class
from robolab.training.wrappers import UntrustedCode, import_named

__all__ = [
    "FORMAT",
    "VERSION",
    "PickleRefused",
    "SafePolicy",
    "pickle_refusal",
    "read_policy",
    "space_from_json",
    "space_to_json",
    "write_policy",
]

FORMAT, VERSION = "robolab-policy", 1
# Where the classes a policy JSON names may come from when the run is not trusted.
POLICY_CLASS_ROOTS = ("torch.nn", "torch.optim", "stable_baselines3", "robolab")


class PickleRefused(UntrustedCode):
    """A run's only policy is in SB3's pickled files and the reader does not trust it."""


def pickle_refusal(path: Path, run: Path) -> PickleRefused:
    """The one line that refuses to unpickle ``path`` and names both ways out."""
    return PickleRefused(
        f"{path} is a pickle, which can run any code when loaded, and {run} has no code-free "
        f"policy beside it; if you trust the run pass --trust-pickles (trust_pickles=True), or "
        f"convert it once with 'robolab export {run}'"
    )


# -- spaces ----------------------------------------------------------------------------------
def _numbers(value: Any) -> Any:
    """Nested lists of numbers with non-finite floats as strings (strict JSON)."""
    if isinstance(value, list):
        return [_numbers(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return "nan" if np.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


def _unnumbers(value: Any) -> Any:
    if isinstance(value, list):
        return [_unnumbers(v) for v in value]
    if value in ("inf", "-inf", "nan"):
        return float(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{value!r} is not a number")
    return value


def _bound(array: np.ndarray) -> Any:
    flat = array.reshape(-1)
    if flat.size and np.array_equal(flat, np.full_like(flat, flat[0]), equal_nan=True):
        return _numbers(flat[0].item())
    return _numbers(array.tolist())


def space_to_json(space: gym.Space) -> dict[str, Any]:
    """``space`` as SPACE (see the module docstring); a ValueError for a kind it has not."""
    spaces = gym.spaces
    if isinstance(space, spaces.Box):
        return {
            "type": "Box",
            "dtype": space.dtype.name,
            "shape": list(space.shape),
            "low": _bound(space.low),
            "high": _bound(space.high),
        }
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.MultiDiscrete):
        return {
            "type": "MultiDiscrete",
            "nvec": space.nvec.tolist(),
            "dtype": space.dtype.name,
            "start": space.start.tolist(),
        }
    if isinstance(space, spaces.MultiBinary):
        n = space.n
        return {
            "type": "MultiBinary",
            "n": n if isinstance(n, int) else list(np.asarray(n).tolist()),
        }
    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": [[k, space_to_json(s)] for k, s in space.spaces.items()]}
    raise ValueError(f"the code-free policy format has no {type(space).__name__} space")


def _dtype(text: Any) -> np.dtype:
    dtype = np.dtype(str(text))
    if dtype.kind not in "biuf":  # numbers only: no object or structured dtypes
        raise ValueError(f"dtype {text!r} is not a number type")
    return dtype


def space_from_json(data: Any) -> gym.Space:
    """The space SPACE describes (ValueError if it is not one)."""
    spaces = gym.spaces
    if not isinstance(data, dict):
        raise ValueError(f"a space must be a mapping, got {data!r}")
    kind = data.get("type")
    if kind == "Box":
        dtype = _dtype(data["dtype"])
        shape = tuple(int(n) for n in data["shape"])
        low, high = (np.array(_unnumbers(data[k]), dtype=dtype) for k in ("low", "high"))
        if low.ndim == 0:
            low = np.full(shape, low, dtype=dtype)
        if high.ndim == 0:
            high = np.full(shape, high, dtype=dtype)
        return spaces.Box(low=low, high=high, shape=shape, dtype=dtype)
    if kind == "Discrete":
        return spaces.Discrete(int(data["n"]), start=int(data.get("start", 0)))
    if kind == "MultiDiscrete":
        dtype = _dtype(data["dtype"])
        return spaces.MultiDiscrete(
            np.array(data["nvec"], dtype=dtype),
            dtype=dtype,
            start=np.array(data["start"], dtype=dtype),
        )
    if kind == "MultiBinary":
        n = data["n"]
        return spaces.MultiBinary(int(n) if isinstance(n, int) else [int(x) for x in n])
    if kind == "Dict":
        return spaces.Dict([(str(k), space_from_json(s)) for k, s in data["spaces"]])
    raise ValueError(f"unknown space type {kind!r}")


# -- constructor arguments ---------------------------------------------------------------------
_CLASS, _FLOAT = "$class", "$float"  # a class by name; a float JSON has no number for


def _encode(value: Any, where: str) -> Any:
    if isinstance(value, type):
        return {_CLASS: f"{value.__module__}:{value.__qualname__}"}
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return {_FLOAT: _numbers(value)}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_encode(v, where) for v in value]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value) or {_CLASS, _FLOAT} & set(value):
            raise ValueError(f"{where}: {value!r} has keys the policy format cannot write")
        return {k: _encode(v, where) for k, v in value.items()}
    raise ValueError(
        f"{where}: {value!r} ({type(value).__name__}) cannot be written as data; the "
        "code-free format holds numbers, strings, lists, mappings and classes"
    )


def _decode(value: Any, trusted: bool, where: str) -> Any:
    if isinstance(value, list):
        return [_decode(v, trusted, where) for v in value]
    if isinstance(value, dict):
        if set(value) == {_CLASS}:
            return _policy_class(str(value[_CLASS]), trusted, where)
        if set(value) == {_FLOAT}:
            return float(_unnumbers(value[_FLOAT]))
        return {str(k): _decode(v, trusted, where) for k, v in value.items()}
    return value


def _policy_class(name: str, trusted: bool, where: str) -> type:
    import torch

    return import_named(
        name,
        f"{where}: class",
        trusted=trusted,
        roots=POLICY_CLASS_ROOTS,
        base=(torch.nn.Module, torch.optim.Optimizer),
    )


def _policy_kwargs(model: Any) -> dict[str, Any]:
    """What the algorithm passed to its policy class besides the spaces and the schedule."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    kwargs = dict(model.policy_kwargs or {})
    if isinstance(model, OnPolicyAlgorithm):
        kwargs["use_sde"] = model.use_sde  # passed on its own by OnPolicyAlgorithm
    return kwargs


# -- normalisation -----------------------------------------------------------------------------
class Normalizer:
    """VecNormalize's ``normalize_obs`` from its saved statistics (nothing else of it)."""

    def __init__(
        self, keys: list[str] | None, means: list[np.ndarray], variances: list[np.ndarray],
        clip_obs: float, epsilon: float,
    ) -> None:  # fmt: skip
        self.keys, self.means, self.variances = keys, means, variances
        self.clip_obs, self.epsilon = float(clip_obs), float(epsilon)

    def _one(self, obs: np.ndarray, i: int) -> np.ndarray:
        scaled = (obs - self.means[i]) / np.sqrt(self.variances[i] + self.epsilon)
        return np.clip(scaled, -self.clip_obs, self.clip_obs).astype(np.float32)

    def __call__(self, obs: Any) -> Any:
        out = copy.deepcopy(obs)
        if isinstance(obs, dict) and self.keys is not None:
            for i, key in enumerate(self.keys):
                out[key] = self._one(obs[key], i)
            return out
        return self._one(out, 0)


def _normalizer_of(vecnorm: Any) -> tuple[dict[str, Any], dict[str, np.ndarray]] | None:
    """``(settings, arrays)`` of a VecNormalize that normalises observations, else None."""
    if vecnorm is None or not vecnorm.norm_obs:
        return None
    if isinstance(vecnorm.obs_rms, dict):
        keys: list[str] | None = list(vecnorm.norm_obs_keys)
        stats = [vecnorm.obs_rms[k] for k in keys]
    else:
        keys, stats = None, [vecnorm.obs_rms]
    arrays = {}
    for i, rms in enumerate(stats):
        arrays[f"mean_{i}"] = np.asarray(rms.mean, dtype=np.float64)
        arrays[f"var_{i}"] = np.asarray(rms.var, dtype=np.float64)
    settings = {
        "keys": keys,
        "clip_obs": float(vecnorm.clip_obs),
        "epsilon": float(vecnorm.epsilon),
    }
    return settings, arrays


# -- writing -----------------------------------------------------------------------------------
def _weights_bytes(policy: Any) -> bytes:
    """The policy's ``state_dict()`` as safetensors, each tensor that another entry also
    names (a shared features extractor) stored once under its first name; safetensors'
    ``load_model`` ties them again."""
    from safetensors.torch import save

    kept: dict[str, Any] = {}
    seen: set[tuple[int, int, tuple[int, ...], tuple[int, ...]]] = set()
    for key, tensor in policy.state_dict().items():
        view = (
            tensor.untyped_storage().data_ptr(),
            tensor.storage_offset(),
            tuple(tensor.shape),
            tuple(tensor.stride()),
        )
        if view not in seen or tensor.numel() == 0:
            seen.add(view)
            kept[key] = tensor.detach().contiguous()
    return save(kept)


def policy_alias(model: Any) -> str:
    """The algorithm's name for its policy class (MlpPolicy, MultiInputPolicy, ...)."""
    for alias, cls in type(model).policy_aliases.items():
        if type(model.policy) is cls:
            return alias
    raise ValueError(
        f"{type(model.policy).__name__} is not one of {type(model).__name__}'s policies "
        f"({', '.join(type(model).policy_aliases)}); the code-free format names one of them"
    )


def _algo_name(model: Any) -> str:
    for algo in DEEP_ALGOS:
        if type(model) is deep_algo_class(algo):
            return algo
    raise ValueError(f"{type(model).__name__} is not one of robolab's algorithms")


def write_policy(
    model: Any, folder: Path, name: str, vecnorm: Any = None, *, deterministic: bool = True
) -> dict[str, str]:
    """Write ``model``'s policy (with the statistics of ``vecnorm``, a VecNormalize, if it
    normalises observations) as ``folder/<name>.*``; the JSON last. Returns the files written
    (``policy``: the JSON, ``policy_weights``, ``policy_normalize``) by name in ``folder``."""
    folder = Path(folder)
    where = f"{folder / name}.json"
    info: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "algo": _algo_name(model),
        "policy": policy_alias(model),
        "observation_space": space_to_json(model.observation_space),
        "action_space": space_to_json(model.action_space),
        "policy_kwargs": _encode(_policy_kwargs(model), f"{where}: policy_kwargs"),
        "deterministic": bool(deterministic),
        "exploration_rate": float(getattr(model, "exploration_rate", 0.0)),
        "timesteps": int(model.num_timesteps),
        "normalize": None,
    }
    files = {"weights": f"{name}.safetensors"}
    atomic_write_bytes(folder / files["weights"], _weights_bytes(model.policy))
    norm = _normalizer_of(vecnorm)
    if norm is not None:
        info["normalize"], arrays = norm
        files["normalize"] = f"{name}_normalize.npz"
        with atomic_path(folder / files["normalize"]) as tmp:
            np.savez(tmp, **arrays)
    runs.write_manifest(folder, name, files, **info)
    return {"policy": f"{name}.json"} | {f"policy_{k}": v for k, v in files.items()}


# -- reading -----------------------------------------------------------------------------------
class SafePolicy:
    """A policy read from the code-free format: ``predict`` as ``model.predict`` does."""

    def __init__(self, path: Path, info: dict[str, Any], policy: Any, normalizer: Any) -> None:
        self.path, self.info, self.policy, self.normalizer = path, info, policy, normalizer
        self.algo: str = info["algo"]
        self.deterministic = bool(info.get("deterministic", True))
        self.exploration_rate = float(info.get("exploration_rate", 0.0))
        self.observation_space, self.action_space = policy.observation_space, policy.action_space

    def set_random_seed(self, seed: int) -> None:
        """What ``model.set_random_seed`` seeds for a model without an env: Python's, NumPy's
        and torch's global generators and the action space."""
        from stable_baselines3.common.utils import set_random_seed

        set_random_seed(seed)
        self.action_space.seed(seed)

    def normalize(self, obs: Any) -> Any:
        return obs if self.normalizer is None else self.normalizer(obs)

    def predict(self, obs: Any, deterministic: bool | None = None) -> np.ndarray:
        """The action for ``obs`` (already normalised), a batch or one observation."""
        deterministic = self.deterministic if deterministic is None else deterministic
        if self.algo == "dqn" and not deterministic and np.random.rand() < self.exploration_rate:
            # DQN.predict's epsilon-greedy exploration, draw for draw.
            if self.policy.is_vectorized_observation(obs):
                first = obs[next(iter(obs))] if isinstance(obs, dict) else obs
                return np.array([self.action_space.sample() for _ in range(first.shape[0])])
            return np.array(self.action_space.sample())
        action, _ = self.policy.predict(obs, deterministic=deterministic)
        return action

    def __call__(self, obs: Any) -> np.ndarray:
        return self.predict(self.normalize(obs))


def _refuse(path: Path, reason: str) -> ValueError:
    return ValueError(
        f"{path} is not a readable robolab policy ({reason}); export it again from a model "
        "you trust ('robolab export RUN'), or retrain"
    )


def read_info(path: Path) -> dict[str, Any]:
    """The JSON of a policy, its files checked against their SHA-256 (ValueError if not)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")
    info, problem = runs.verify_manifest(path)
    if problem is not None:
        raise _refuse(path, problem)
    if info.get("format") != FORMAT or info.get("version") != VERSION:
        raise _refuse(
            path,
            f"format {info.get('format')!r} version {info.get('version')!r}, not {FORMAT} {VERSION}",
        )
    if info.get("algo") not in DEEP_ALGOS:
        raise _refuse(path, f"unknown algorithm {info.get('algo')!r}")
    return info


def read_policy(path: str | Path, *, trusted: bool = False) -> SafePolicy:
    """The policy of ``<name>.json`` (and the files it names), rebuilt without unpickling
    anything; ``trusted`` also lets it name classes outside ``POLICY_CLASS_ROOTS``."""
    from safetensors import SafetensorError
    from safetensors.torch import load_model
    from stable_baselines3.common.utils import ConstantSchedule

    path = Path(path)
    info = read_info(path)
    cls = deep_algo_class(info["algo"])
    try:
        policy_cls = cls.policy_aliases[info["policy"]]
        observation_space = space_from_json(info["observation_space"])
        action_space = space_from_json(info["action_space"])
        kwargs = _decode(info.get("policy_kwargs") or {}, trusted, str(path))
        if not isinstance(kwargs, dict):
            raise ValueError(f"policy_kwargs must be a mapping, got {kwargs!r}")
    except UntrustedCode:
        raise
    except (KeyError, TypeError, ValueError) as err:
        raise _refuse(path, f"{type(err).__name__}: {err}") from None
    try:
        policy = policy_cls(observation_space, action_space, ConstantSchedule(0.0), **kwargs)
    except (TypeError, ValueError, AssertionError, KeyError) as err:
        raise _refuse(path, f"SB3 cannot build its {info['policy']}: {err}") from None
    try:
        load_model(policy, path.parent / info["files"]["weights"], strict=True, device="cpu")
    except (RuntimeError, SafetensorError, OSError, ValueError) as err:
        raise _refuse(
            path, f"its weights do not fit the network: {' '.join(str(err).split())[:300]}"
        ) from None
    policy.set_training_mode(False)
    normalizer = None
    if info.get("normalize") is not None:
        normalizer = _read_normalizer(path, info)
    return SafePolicy(path, info, policy, normalizer)


def _read_normalizer(path: Path, info: dict[str, Any]) -> Normalizer:
    settings = info["normalize"]
    try:
        with np.load(path.parent / info["files"]["normalize"], allow_pickle=False) as data:
            keys = settings.get("keys")
            count = 1 if keys is None else len(keys)
            means = [data[f"mean_{i}"] for i in range(count)]
            variances = [data[f"var_{i}"] for i in range(count)]
        return Normalizer(
            None if keys is None else [str(k) for k in keys],
            means,
            variances,
            float(settings["clip_obs"]),
            float(settings["epsilon"]),
        )
    except (KeyError, TypeError, ValueError, OSError) as err:
        raise _refuse(path, f"its normalisation statistics: {type(err).__name__}: {err}") from None
