"""A run directory from someone else runs none of their code (training/deep/safe_policy.py).

Every pickled file of a deep run (the model zips' serialized spaces, VecNormalize's
statistics, the replay buffer) gets a payload that writes a marker file when unpickled;
evaluate, render and report of that directory must write no marker. The code-free policy
gives SB3's actions on 1,000 observations, deterministic and sampled.
"""

from __future__ import annotations

import base64
import contextlib
import itertools
import json
import pickle
import shutil
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

from robolab.cli import main
from robolab.training import runs
from robolab.training.config import ConfigError
from robolab.training.deep.run import (
    build_model,
    export_run,
    init_policy,
    load_vecnormalize,
    make_vec,
    parse_policy_kwargs,
    resolve_deep,
    train_deep,
)
from robolab.training.deep.safe_policy import (
    read_policy,
    space_from_json,
    space_to_json,
    write_policy,
)
from robolab.training.policies import DeepPolicy, load_policy, policy_source


class Payload:
    """Unpickled, it writes ``marker``: what a hostile run directory would do instead."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('ran')",))


def _poison_zip(path: Path, payload: bytes) -> None:
    """Replace the serialized observation space in an SB3 model zip's ``data`` by ``payload``
    (SB3 stores it base64 cloudpickle under ':serialized:'; loading unpickles it)."""
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    data["observation_space"][":serialized:"] = base64.b64encode(payload).decode()
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)


def _pickled_files(run: Path) -> list[Path]:
    return sorted(p for p in run.rglob("*") if p.suffix in (".zip", ".pkl"))


def _poison(run: Path, marker: Path) -> list[Path]:
    payload = pickle.dumps(Payload(marker))
    files = _pickled_files(run)
    for path in files:
        if path.suffix == ".zip":
            _poison_zip(path, payload)
        else:
            path.write_bytes(payload)
    return files


def _drop_safe_files(run: Path) -> None:
    """``run`` as SB3's files alone make it (a run from before the code-free format, or one
    whose sender removed it): no code-free files, checkpoint manifests without them."""
    for path in run.rglob("*"):
        if path.suffix in (".safetensors", ".npz") or path.name.endswith("policy.json"):
            path.unlink()
    for manifest_path in (run / runs.CHECKPOINTS).glob("*.json"):
        manifest = json.loads(manifest_path.read_text())
        files = {k: v for k, v in manifest["files"].items() if not k.startswith("policy")}
        info = {k: v for k, v in manifest.items() if k not in ("files", "sha256")}
        runs.write_manifest(manifest_path.parent, manifest_path.stem, files, **info)


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory) -> Path:
    """A tiny SAC run with normalisation: every kind of pickled file (model zips, VecNormalize
    statistics, a replay buffer in each checkpoint) beside its code-free policy."""
    config = resolve_deep(
        "robolab/CartPoleContinuous-v0",
        "sac",
        n_timesteps=96,
        overrides={
            "n_envs": 1,
            "learning_starts": 32,
            "batch_size": 16,
            "buffer_size": 1000,
            "train_freq": 8,
            "gradient_steps": 1,
            "eval_freq": 48,
            "eval_episodes": 1,
            "checkpoint_freq": 48,
            "max_episode_steps": 20,
            "normalize": True,
            "policy_kwargs": "dict(net_arch=[16, 16])",
        },
    )
    return train_deep(config, runs_root=tmp_path_factory.mktemp("sac"), progress=False).run


@pytest.fixture
def run_copy(sac_run, tmp_path) -> Path:
    run = tmp_path / sac_run.name
    shutil.copytree(sac_run, run, ignore=shutil.ignore_patterns(".lock", "tb_*"))
    return run


def _one_line(capsys, argv: list[str]) -> str:
    """The one error line of a refused command (after any progress lines on stderr)."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("robolab ")]
    assert len(errors) == 1 and err.endswith(errors[0]), err
    return errors[0]


def _commands(run: Path, tmp_path: Path) -> dict[str, list[str]]:
    return {
        "evaluate": ["evaluate", str(run), "--episodes", "1", "--json"],
        "render": [
            "render",
            str(run),
            "--episodes",
            "1",
            "--max-steps",
            "3",
            "--width",
            "64",
            "--height",
            "48",
            "--out",
            str(tmp_path / "video.mp4"),
            "--json",
        ],
        "report": ["report", str(run), "--out", str(tmp_path / "page.html")],
    }


def test_every_pickled_file_holds_a_payload_that_runs_when_unpickled(run_copy, tmp_path):
    # The payloads are real: SB3's own loaders run each one (so the tests below can fail).
    from stable_baselines3 import SAC

    files = _pickled_files(run_copy)
    names = {p.name for p in files}
    assert {"best_model.zip", "model.zip", "best_vecnormalize.pkl", "vecnormalize.pkl"} <= names
    assert any(n.endswith("_replay.pkl") for n in names)
    for i, path in enumerate(files):
        marker = tmp_path / f"marker{i}"
        payload = pickle.dumps(Payload(marker))
        if path.suffix == ".zip":
            _poison_zip(path, payload)
        else:
            path.write_bytes(payload)
        if path.suffix == ".zip":
            with pytest.raises(Exception):  # noqa: B017 - the payload is not a space
                SAC.load(path, device="cpu")
        elif path.name.endswith("_replay.pkl"):
            model = SAC("MlpPolicy", "Pendulum-v1", buffer_size=10, device="cpu")
            with pytest.raises(Exception):  # noqa: B017
                model.load_replay_buffer(path)
        else:
            with pytest.raises(Exception):  # noqa: B017
                load_vecnormalize(path)
        assert marker.read_text() == "ran", path.name


@pytest.mark.parametrize("command", ["evaluate", "render", "report"])
def test_a_poisoned_run_is_played_from_its_code_free_files(command, run_copy, tmp_path, capsys):
    marker = tmp_path / "marker"
    _poison(run_copy, marker)
    assert main(_commands(run_copy, tmp_path)[command]) == 0, capsys.readouterr().err
    assert not marker.exists()
    if command == "evaluate":
        out = json.loads(capsys.readouterr().out)
        assert out["policy_file"] == str(run_copy / "best_policy.json")


@pytest.mark.parametrize("command", ["evaluate", "render", "report"])
def test_a_run_with_only_pickles_is_refused_in_one_line(command, run_copy, tmp_path, capsys):
    marker = tmp_path / "marker"
    _poison(run_copy, marker)
    _drop_safe_files(run_copy)
    err = _one_line(capsys, _commands(run_copy, tmp_path)[command])
    assert f"robolab {command}: error: {run_copy / 'best_model.zip'} is a pickle" in err
    assert "--trust-pickles" in err and f"robolab export {run_copy}" in err
    assert not marker.exists()
    # Trusting it is the user's word: the payload then runs (SB3 fails on it afterwards).
    with contextlib.suppress(Exception):
        main([*_commands(run_copy, tmp_path)[command], "--trust-pickles"])
    assert marker.read_text() == "ran"


def test_final_and_checkpoints_are_refused_too_and_nothing_runs(run_copy, tmp_path, capsys):
    marker = tmp_path / "marker"
    _poison(run_copy, marker)
    _drop_safe_files(run_copy)
    (run_copy / "best_model.zip").unlink()
    err = _one_line(capsys, ["evaluate", str(run_copy), "--final", "--episodes", "1"])
    assert f"{run_copy / 'model.zip'} is a pickle" in err
    (run_copy / "model.zip").unlink()
    err = _one_line(capsys, ["evaluate", str(run_copy), "--episodes", "1"])
    assert "_model.zip is a pickle" in err and "checkpoints" in err
    with pytest.raises(ValueError, match="is a pickle"):
        policy_source(run_copy)
    assert not marker.exists()


def test_export_converts_a_trusted_run_and_keeps_its_actions(run_copy, tmp_path, capsys):
    before = DeepPolicy(run_copy, trust_pickles=True)
    _drop_safe_files(run_copy)
    assert main(["export", str(run_copy)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"wrote {run_copy / 'best_policy.json'} (best_policy.safetensors, " + (
        "best_policy_normalize.npz)"
    )
    assert len(out) == 2 + len(runs.intact_checkpoints(run_copy))
    # The checkpoints' manifests list their new files, and stay intact.
    for _, manifest, problem in runs.intact_checkpoints(run_copy):
        assert problem is None and manifest["files"]["policy"].endswith("_policy.json")
    after = DeepPolicy(run_copy)
    assert after.path == run_copy / "best_policy.json"
    obs = np.random.default_rng(1).normal(scale=3, size=(1000, 4))
    np.testing.assert_array_equal(after(obs), before(obs))
    assert [p.name for p in run_copy.rglob("*part*")] == []


def test_a_half_written_or_mixed_policy_is_refused(run_copy, capsys):
    (run_copy / "best_policy.safetensors").write_bytes(
        (run_copy / "policy.safetensors").read_bytes()
    )
    err = _one_line(capsys, ["evaluate", str(run_copy), "--episodes", "1"])
    assert "best_policy.json is not a readable robolab policy" in err
    assert "does not match its SHA-256" in err


def test_a_policy_json_naming_code_outside_robolab_runs_nothing(
    run_copy, tmp_path, monkeypatch, capsys
):
    module, marker = _hostile_module(tmp_path, monkeypatch)
    info = json.loads((run_copy / "best_policy.json").read_text())
    info["policy_kwargs"]["activation_fn"] = {"$class": f"{module}:Anything"}
    (run_copy / "best_policy.json").write_text(json.dumps(info))
    err = _one_line(capsys, ["evaluate", str(run_copy), "--episodes", "1"])
    assert f"'{module}:Anything' is outside those packages" in err and "--trust-pickles" in err
    # A class of an allowed package that is not a network part is refused as well.
    info["policy_kwargs"]["activation_fn"] = {"$class": "robolab.fileio:DirectoryLock"}
    (run_copy / "best_policy.json").write_text(json.dumps(info))
    assert "is not a Module or Optimizer" in _one_line(capsys, ["evaluate", str(run_copy)])
    assert not marker.exists()


_MODULES = itertools.count()


def _hostile_module(tmp_path: Path, monkeypatch) -> tuple[str, Path]:
    """An importable module outside robolab's packages (a new name each time, so that an
    import in one test does not hide another's) whose import writes a marker."""
    name = f"hostile_module_{next(_MODULES)}"
    marker = tmp_path / "imported"
    folder = tmp_path / "site"
    folder.mkdir()
    monkeypatch.delitem(sys.modules, name, raising=False)
    (folder / f"{name}.py").write_text(
        f"open({str(marker)!r}, 'w').write('ran')\n"
        "import gymnasium as gym\n"
        "class Anything(gym.Wrapper):\n"
        "    pass\n"
    )
    monkeypatch.syspath_prepend(str(folder))
    return name, marker


@pytest.mark.parametrize(
    "setting, message",
    [
        ({"env_wrapper": "MODULE:Anything"}, "is outside those packages"),
        ({"env_wrapper": [{"MODULE:Anything": {}}]}, "is outside those packages"),
        ({"env_wrapper": "robolab.fileio:os.system"}, "reaches into another module"),
        ({"env_wrapper": "robolab.training.wrappers:import_named"}, "is not a Wrapper"),
        ({"env": "MODULE:Anything-v0"}, "names a module to import"),
    ],
)
def test_a_hostile_config_runs_nothing(setting, message, run_copy, tmp_path, monkeypatch, capsys):
    module, marker = _hostile_module(tmp_path, monkeypatch)
    setting = yaml.safe_load(yaml.safe_dump(setting).replace("MODULE", module))
    config = runs.load_config(run_copy) | setting
    (run_copy / "config.yaml").write_text(yaml.safe_dump(config))
    for argv in _commands(run_copy, tmp_path).values():
        assert message in _one_line(capsys, argv)
    assert not marker.exists()
    if "env_wrapper" in setting and module in str(setting):
        # Trusted, the wrapper is the user's choice: imported as before.
        main(["evaluate", str(run_copy), "--episodes", "1", "--trust-pickles"])
        assert marker.exists()


def test_robolabs_own_wrappers_need_no_trust(run_copy, capsys):
    config = runs.load_config(run_copy) | {"env_wrapper": "gymnasium.wrappers:ClipAction"}
    (run_copy / "config.yaml").write_text(yaml.safe_dump(config))
    assert main(["evaluate", str(run_copy), "--episodes", "1", "--json"]) == 0


# -- policy_kwargs as data -----------------------------------------------------------------------
ESCAPE = (
    "dict(x=[c for c in ().__class__.__base__.__subclasses__() if c.__name__ == '_wrap_close']"
    "[0].__init__.__globals__['system']('touch {marker}'))"
)


def test_an_escaping_policy_kwargs_runs_nothing(tmp_path, capsys):
    marker = tmp_path / "escaped"
    hostile = tmp_path / "hostile.yaml"
    hostile.write_text(yaml.safe_dump({"policy_kwargs": ESCAPE.format(marker=marker)}))
    argv = ["train", "--env", "robolab/CartPole-v0", "--algo", "ppo", "--timesteps", "64"]
    argv += ["--config", str(hostile), "--runs", str(tmp_path / "runs"), "n_envs=1", "n_steps=32"]
    err = _one_line(capsys, argv)
    assert "policy_kwargs" in err and "is not allowed" in err
    assert not marker.exists() and not (tmp_path / "runs").exists()


@pytest.mark.parametrize(
    "text",
    [
        "dict(x=__import__('os').system('true'))",
        "dict(x=nn.__dict__)",
        "dict(x=nn.functional)",
        "dict(**{'a': 1})",
        "dict(x=open('/etc/passwd'))",
        "dict(x=(lambda: 1)())",
    ],
)
def test_policy_kwargs_take_data_only(text):
    with pytest.raises(ConfigError, match="policy_kwargs"):
        parse_policy_kwargs(text)


def test_policy_kwargs_read_as_the_shipped_configs_mean_them():
    import torch.nn as nn

    from robolab.training.config import DEEP_DIR

    texts = set()
    for file in DEEP_DIR.glob("*.yaml"):
        for settings in (yaml.safe_load(file.read_text()) or {}).values():
            if isinstance(settings, dict) and isinstance(settings.get("policy_kwargs"), str):
                texts.add(settings["policy_kwargs"])
    assert texts
    for text in texts:  # what Python itself makes of them
        expected = eval(text, {"__builtins__": {}}, {"dict": dict, "nn": nn})  # noqa: S307
        assert parse_policy_kwargs(text) == expected
    rl_zoo = "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[256, 256], vf=[256, 256]), optimizer_kwargs={'eps': 1e-5}, a=(1, 2.5, None, True))"
    assert parse_policy_kwargs(rl_zoo) == eval(
        rl_zoo, {"__builtins__": {}}, {"dict": dict, "nn": nn}
    )  # noqa: S307


# -- the format: spaces and round trips ------------------------------------------------------------
@pytest.mark.parametrize(
    "space",
    [
        gym.spaces.Box(-np.inf, np.inf, (4,), np.float64),
        gym.spaces.Box(np.array([-1.0, 0.5], np.float32), np.array([2.0, np.inf], np.float32)),
        gym.spaces.Box(0, 255, (3, 5, 5), np.uint8),
        gym.spaces.Box(np.float32(0.1), np.float32(0.7), (2, 2), np.float32),
        gym.spaces.Discrete(5, start=-2),
        gym.spaces.MultiDiscrete([3, 4, 2], start=[1, 0, -1]),
        gym.spaces.MultiBinary([2, 3]),
        gym.spaces.Dict(
            [
                ("vector", gym.spaces.Box(-1, 1, (3,))),
                ("maps", gym.spaces.Box(0, 255, (2, 4, 4), np.uint8)),
            ]
        ),
    ],
)
def test_spaces_round_trip_exactly(space):
    text = json.dumps(space_to_json(space), allow_nan=False)  # strict JSON
    back = space_from_json(json.loads(text))
    assert type(back) is type(space) and back == space
    if isinstance(space, gym.spaces.Box):
        assert back.dtype == space.dtype and back.shape == space.shape
        np.testing.assert_array_equal(back.low, space.low)
        np.testing.assert_array_equal(back.high, space.high)
    if isinstance(space, gym.spaces.Dict):
        assert list(back.spaces) == list(space.spaces)  # the order the policy encodes them in


def _model(env_id: str, algo: str, tmp_path: Path, **overrides):
    tiny = {
        "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
        "dqn": {"learning_starts": 16, "batch_size": 16, "buffer_size": 500, "train_freq": 4},
        "sac": {"learning_starts": 16, "batch_size": 16, "buffer_size": 500, "train_freq": 4},
        "td3": {"learning_starts": 16, "batch_size": 16, "buffer_size": 500, "train_freq": 4},
    }[algo]
    config = resolve_deep(env_id, algo, overrides={"n_envs": 1, **tiny, **overrides})
    venv = make_vec(config, training=True)
    if config.normalize:
        from stable_baselines3.common.vec_env import VecNormalize

        venv = VecNormalize(venv, gamma=0.99)
    model = build_model(config, venv)
    model.learn(160)
    return model, venv


def _observations(space: gym.Space, n: int = 1000) -> list:
    space.seed(0)
    if isinstance(space, gym.spaces.Box) and not np.isfinite(space.low).all():
        rng = np.random.default_rng(0)
        return list(rng.normal(scale=3.0, size=(n, *space.shape)).astype(space.dtype))
    return [space.sample() for _ in range(n)]


@pytest.mark.parametrize(
    "env_id, algo, overrides",
    [
        ("robolab/CartPoleContinuous-v0", "ppo", {"normalize": True}),
        ("robolab/CartPole-v0", "dqn", {"exploration_fraction": 0.5}),
        ("robolab/CartPoleContinuous-v0", "sac", {"policy_kwargs": "dict(net_arch=[32, 32])"}),
        ("robolab/CartPoleContinuous-v0", "td3", {"policy_kwargs": "dict(net_arch=[32, 32])"}),
        (
            "robolab/CleanerTiles-v0",
            "ppo",
            {
                "env_kwargs": {"layout": "empty-6x6"},
                "train_env_kwargs": {},
                "max_episode_steps": 16,
            },
        ),
    ],
)
def test_the_code_free_policy_acts_as_the_sb3_model(env_id, algo, overrides, tmp_path):
    model, venv = _model(env_id, algo, tmp_path, **overrides)
    vecnorm = model.get_vec_normalize_env()
    write_policy(model, tmp_path, "p", vecnorm, deterministic=False)
    safe = read_policy(tmp_path / "p.json")
    assert safe.policy.observation_space == model.observation_space
    assert type(safe.policy) is type(model.policy)
    if env_id == "robolab/CleanerTiles-v0":
        assert type(safe.policy.features_extractor).__name__ == "MapsExtractor"
    if algo == "dqn":
        assert 0 < safe.exploration_rate == model.exploration_rate < 1

    def sb3(obs, deterministic):
        obs = obs if vecnorm is None else vecnorm.normalize_obs(obs)
        return model.predict(obs, deterministic=deterministic)[0]

    observations = _observations(model.observation_space)
    for deterministic in (True, False):
        for seed in (0, 7):  # sampled: the same draws from the same seed
            safe.set_random_seed(seed)
            ours = [safe.predict(safe.normalize(o), deterministic) for o in observations]
            model.set_random_seed(seed)
            theirs = [sb3(o, deterministic) for o in observations]
            np.testing.assert_array_equal(np.array(ours), np.array(theirs))
    if not isinstance(model.observation_space, gym.spaces.Dict):  # one batch of 1,000 as well
        batch = np.stack(observations)
        np.testing.assert_array_equal(safe.predict(safe.normalize(batch), True), sb3(batch, True))
    if algo == "dqn":  # epsilon-greedy did sample: not every action is the greedy one
        safe.set_random_seed(0)
        sampled = [int(safe.predict(o, False)) for o in observations]
        greedy = [int(safe.predict(o, True)) for o in observations]
        assert sampled != greedy
    venv.close()


def test_a_deep_run_reads_the_same_policy_from_either_format(sac_run):
    from robolab.training.policies import _Sb3Policy

    obs = np.random.default_rng(2).normal(scale=3, size=(1000, 4))
    for which, name, norm in (
        ("best", "best_model.zip", "best_vecnormalize.pkl"),
        ("final", "model.zip", "vecnormalize.pkl"),
    ):
        safe = DeepPolicy(sac_run, which=which)
        trusted = DeepPolicy(sac_run, which=which, trust_pickles=True)
        assert safe.path.suffix == ".json" and trusted.path == safe.path  # safe files first
        sb3 = _Sb3Policy(sac_run / name, "sac", sac_run / norm)
        np.testing.assert_array_equal(safe.normalize(obs), sb3.normalize(obs))
        np.testing.assert_array_equal(safe(obs), sb3.predict(sb3.normalize(obs), True))


def test_checkpoints_list_their_code_free_policy_and_it_is_not_a_manifest(sac_run):
    checkpoints = runs.intact_checkpoints(sac_run)
    assert [p.stem for p, _, _ in checkpoints] == ["0000000096", "0000000048"]
    for path, manifest, problem in checkpoints:
        assert problem is None
        assert set(manifest["files"]) == {
            "model",
            "replay_buffer",
            "vecnormalize",
            "policy",
            "policy_weights",
            "policy_normalize",
        }
        read_policy(path.parent / manifest["files"]["policy"])


# -- init_from ---------------------------------------------------------------------------------------
def test_init_from_reads_the_code_free_policy_and_refuses_a_pickle(run_copy, tmp_path):
    config = resolve_deep(
        "robolab/CartPoleContinuous-v0",
        "sac",
        overrides={"n_envs": 1, "buffer_size": 100, "policy_kwargs": "dict(net_arch=[16, 16])"},
    )
    model = build_model(config, make_vec(config))
    assert init_policy(model, run_copy) == run_copy / "best_policy.json"
    source = read_policy(run_copy / "best_policy.json")
    for name, value in source.policy.state_dict().items():
        np.testing.assert_array_equal(model.policy.state_dict()[name], value)
    marker = tmp_path / "marker"
    _poison(run_copy, marker)
    _drop_safe_files(run_copy)
    with pytest.raises(ValueError, match="best_model.zip is a pickle.*--trust-pickles"):
        init_policy(model, run_copy)
    with pytest.raises(ValueError, match="is a pickle"):
        init_policy(model, run_copy / "model.zip")
    assert not marker.exists()


def test_train_resume_says_it_runs_the_runs_code(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert (
        "SB3's pickled files (model, replay buffer, statistics), which runs the run's code" in text
    )


def test_load_policy_of_a_tabular_run_names_no_code(tmp_path, monkeypatch):
    from robolab.training.config import resolve
    from robolab.training.tabular.loop import train_tabular

    module, marker = _hostile_module(tmp_path, monkeypatch)
    run = train_tabular(
        resolve("robolab/CartPole-v0", "q-learning", episodes=2), runs_root=tmp_path
    ).run
    config = runs.load_config(run) | {"env_wrapper": f"{module}:Anything"}
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    with pytest.raises(ValueError, match="outside those packages"):
        load_policy(run)
    assert not marker.exists()
    load_policy(run, trust_pickles=True)
    assert marker.exists()


def test_export_refuses_a_tabular_run(tmp_path):
    run = tmp_path / "r"
    run.mkdir()
    runs.save_config(run, {"env": "robolab/CartPole-v0", "algo": "q-learning"})
    with pytest.raises(ConfigError, match="already code-free"):
        export_run(run)


def test_a_tabular_team_run_checks_its_wrappers_before_its_config(tmp_path, monkeypatch, capsys):
    from robolab.training.config import resolve
    from robolab.training.tabular.team import train_team_tabular

    module, marker = _hostile_module(tmp_path, monkeypatch)
    config = resolve("robolab/TeamGrid-v0", "q-learning", episodes=2)
    run = train_team_tabular(config, runs_root=tmp_path, progress=False).run
    saved = runs.load_config(run) | {"env_wrapper": f"{module}:Anything"}
    (run / "config.yaml").write_text(yaml.safe_dump(saved))
    assert "outside those packages" in _one_line(capsys, ["evaluate", str(run)])
    assert not marker.exists()


def test_policy_kwargs_keep_infinite_floats_and_strings_apart():
    from robolab.training.deep.safe_policy import _decode, _encode

    kwargs = {"a": float("inf"), "b": "inf", "c": [float("-inf"), 1.5], "d": {"e": None}}
    text = json.dumps(_encode(kwargs, "test"), allow_nan=False)
    assert _decode(json.loads(text), False, "test") == kwargs
