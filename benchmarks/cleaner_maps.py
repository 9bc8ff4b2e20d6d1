"""The learning cleaner ``robolab/CleanerMaps-v0``: step speed, map cost, reward terms, PPO speed.

Prints one JSON object per measurement, all measured in this one process:

* ``env_steps``: steps/s under seeded random actions of ``Cleaner-v0`` and ``CleanerMaps-v0``
  (maps with known and with seen obstacles, and the flat observation), interleaved in
  blocks so that a busy machine slows them alike; wall and process CPU time;
* ``maps_call``: CPU microseconds per ``CoverageMaps.observe`` and per ``add_cleaned`` of one
  control step's new cells, replayed from an episode of the exact-walk follower;
* ``reward_terms``: each reward term's sum (and sum of magnitudes) over an episode of the
  exact-walk follower and of random bounce on ``seed-room-a``;
* ``update_cost``: CPU ms of one gradient step (batch 256, Adam) of ``MapsExtractor`` and a
  128-128 head per map size, interleaved, and what PPO's 10 epochs of 2,048-step rollouts
  cost per 1,000 env steps;
* ``ppo_speed``: PPO timesteps/s with ``robolab.training.deep.extractors.MapsExtractor`` (4 envs, one
  torch thread, the hyperparameters of ``training/configs/deep/ppo.yaml``) per map size.

* ``smoke`` (only when asked: ``--only smoke``): a PPO run of ``--smoke-steps`` on
  ``seed-room-a`` with the settings of ``ppo.yaml``'s ``robolab/CleanerMaps-v0`` and episodes of
  ``--smoke-episode`` steps, one line per finished training episode (coverage, collisions,
  return), to see whether coverage rises.

Run: ``python benchmarks/cleaner_maps.py`` (``--only steps,maps,terms,update,ppo``).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from _record import add_arguments, record

import robolab  # noqa: F401  (registers the ids)
from robolab.controllers import builtin_policy

VARIANTS = {
    "v0": ("robolab/Cleaner-v0", {}),
    "v1_maps_known": ("robolab/CleanerMaps-v0", {"obstacles": "known"}),
    "v1_maps_seen": ("robolab/CleanerMaps-v0", {"obstacles": "seen"}),
    "v1_flat": ("robolab/CleanerMaps-v0", {"observation": "flat"}),
}


def bench_env_steps(steps: int, seed: int, block: int = 500) -> None:
    envs = {k: gym.make(i, **kw) for k, (i, kw) in VARIANTS.items()}
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, size=(steps, 2)).astype(np.float32)
    wall = dict.fromkeys(envs, 0.0)
    cpu = dict.fromkeys(envs, 0.0)
    for env in envs.values():
        env.reset(seed=seed)
    for start in range(0, steps, block):
        for name, env in envs.items():
            t, c = time.perf_counter(), time.process_time()
            for a in actions[start : start + block]:
                _, _, terminated, truncated, _ = env.step(a)
                if terminated or truncated:
                    env.reset()
            wall[name] += time.perf_counter() - t
            cpu[name] += time.process_time() - c
    for name in envs:
        record(
            "cleaner_maps",
            measurement="env_steps",
            variant=name,
            env=VARIANTS[name][0],
            kwargs=VARIANTS[name][1],
            steps=steps,
            steps_per_second=round(steps / wall[name]),
            steps_per_cpu_second=round(steps / cpu[name]),
            cpu_over_v0=round(cpu[name] / cpu["v0"], 3),
        )


def bench_maps_call(steps: int, seed: int) -> None:
    from robolab.envs.cleaner import CleanerEnv

    env = gym.make("robolab/CleanerMaps-v0")
    raw = env.unwrapped
    policy = builtin_policy("exact", env, seed=seed)
    env.reset(seed=seed)
    poses, news = [], []
    seen = raw.coverage.cleaned.copy()
    for _ in range(steps):
        # The follower reads the pose from v0's flat observation.
        action = policy(CleanerEnv._get_obs(raw))
        _, _, terminated, truncated, _ = env.step(action)
        x, y = raw.robot_position()
        poses.append((x, y, raw.robot_heading()))
        news.append(np.nonzero(raw.coverage.cleaned & ~seen))
        seen = raw.coverage.cleaned.copy()
        if terminated or truncated or policy.finished:
            break
    maps = raw.maps
    t = time.process_time()
    for x, y, h in poses:
        maps.observe(x, y, h)
    observe = (time.process_time() - t) / len(poses)
    maps.reset()
    news = [n for n in news if len(n[0])]  # the env calls add_cleaned only then
    t = time.process_time()
    for iy, ix in news:
        maps.add_cleaned(iy, ix)
    add = (time.process_time() - t) / len(news)
    record(
        "cleaner_maps",
        measurement="maps_call",
        shape=list(env.observation_space["maps"].shape),
        calls=len(poses),
        new_cells_per_step=round(float(np.mean([len(n[0]) for n in news])), 2),
        observe_cpu_us=round(observe * 1e6, 1),
        add_cleaned_cpu_us=round(add * 1e6, 1),
    )


def bench_reward_terms(seed: int) -> None:
    for name in ("exact", "bounce"):
        env = gym.make("robolab/CleanerMaps-v0", observation="flat")
        policy = builtin_policy(name, env, seed=seed)
        obs, info = env.reset(seed=seed)
        sums: dict[str, float] = {}
        magnitudes: dict[str, float] = {}
        steps, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy(obs))
            steps += 1
            for k, v in info.items():
                if k.startswith("reward_"):
                    sums[k] = sums.get(k, 0.0) + v
                    magnitudes[k] = magnitudes.get(k, 0.0) + abs(v)
            if getattr(policy, "finished", False) and not terminated:
                break
        record(
            "cleaner_maps",
            measurement="reward_terms",
            layout="seed-room-a",
            policy=name,
            steps=steps,
            coverage=round(info["coverage"], 4),
            sums={k: round(v, 3) for k, v in sums.items()},
            magnitudes={k: round(v, 3) for k, v in magnitudes.items()},
        )


def bench_update_cost(sizes: list[int], repeats: int = 10) -> None:
    import torch

    from robolab.training.deep.extractors import MapsExtractor

    torch.set_num_threads(1)
    torch.manual_seed(0)
    nets = {}
    for size in sizes:
        space = gym.spaces.Dict(
            {
                "maps": gym.spaces.Box(0, 255, (12, size, size), np.uint8),
                "vector": gym.spaces.Box(-1, 1, (12,), np.float32),
            }
        )
        extractor = MapsExtractor(space)
        head = torch.nn.Sequential(
            torch.nn.Linear(extractor.features_dim, 128),
            torch.nn.Tanh(),
            torch.nn.Linear(128, 128),
            torch.nn.Tanh(),
            torch.nn.Linear(128, 3),
        )
        optimizer = torch.optim.Adam([*extractor.parameters(), *head.parameters()], 3e-4)
        batch = {"maps": torch.rand(256, 12, size, size), "vector": torch.rand(256, 12)}
        nets[size] = (extractor, head, optimizer, batch)
    cpu = dict.fromkeys(nets, 0.0)
    for _ in range(repeats):
        for size, (extractor, head, optimizer, batch) in nets.items():
            c = time.process_time()
            for _ in range(4):
                loss = head(extractor(batch)).pow(2).mean()
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
            cpu[size] += time.process_time() - c
    for size in nets:
        step = cpu[size] / (4 * repeats)
        record(
            "cleaner_maps",
            measurement="update_cost",
            map_shape=[12, size, size],
            cpu_ms_per_gradient_step=round(step * 1e3, 2),
            # 10 epochs of 2,048 steps in batches of 256: 80 gradient steps per rollout
            update_cpu_s_per_1000_env_steps=round(step * 80 / 2.048, 2),
        )


def bench_ppo_speed(steps: int, seed: int, sizes: list[int]) -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from robolab.training.deep.extractors import MapsExtractor

    torch.set_num_threads(1)
    for size in sizes:
        venv = make_vec_env(
            "robolab/CleanerMaps-v0", n_envs=4, seed=seed, env_kwargs={"map_size": size}
        )
        model = PPO(
            "MultiInputPolicy",
            venv,
            n_steps=512,
            batch_size=256,
            n_epochs=10,
            seed=seed,
            device="cpu",
            policy_kwargs={"features_extractor_class": MapsExtractor},
        )
        t, c = time.perf_counter(), time.process_time()
        model.learn(steps)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        record(
            "cleaner_maps",
            measurement="ppo_speed",
            map_shape=list(venv.observation_space["maps"].shape),
            timesteps=int(model.num_timesteps),
            steps_per_second=round(model.num_timesteps / wall),
            steps_per_cpu_second=round(model.num_timesteps / cpu),
        )


def bench_smoke(steps: int, episode: int, seed: int) -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    from robolab.training.deep.extractors import MapsExtractor

    torch.set_num_threads(1)
    venv = make_vec_env(
        "robolab/CleanerMaps-v0", n_envs=4, seed=seed, env_kwargs={"max_episode_steps": episode}
    )
    start = time.perf_counter()

    class Episodes(BaseCallback):
        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                if done:
                    record(
                        "cleaner_maps",
                        measurement="smoke",
                        timesteps=int(self.num_timesteps),
                        coverage=round(info["coverage"], 4),
                        collisions=info["collisions"],
                        episode_return=round(float(info["episode"]["r"]), 2),
                        wall_seconds=round(time.perf_counter() - start),
                    )
            return True

    model = PPO(
        "MultiInputPolicy",
        venv,
        n_steps=512,
        batch_size=256,
        gae_lambda=0.95,
        gamma=0.995,
        n_epochs=10,
        ent_coef=0.001,
        learning_rate=3e-4,
        seed=seed,
        device="cpu",
        policy_kwargs={"features_extractor_class": MapsExtractor, "net_arch": [128, 128]},
    )
    model.learn(steps, callback=Episodes())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6000, help="env steps per variant")
    parser.add_argument("--ppo-steps", type=int, default=20_480)
    parser.add_argument("--ppo-sizes", default="16,24,32", help="map sizes for ppo_speed")
    parser.add_argument("--only", default="steps,maps,terms,update,ppo")
    parser.add_argument("--smoke-steps", type=int, default=200_000)
    parser.add_argument("--smoke-episode", type=int, default=1500, help="control steps")
    parser.add_argument("--seed", type=int, default=0)
    add_arguments(parser)
    args = parser.parse_args()
    only = set(args.only.split(","))
    if "steps" in only:
        bench_env_steps(args.steps, args.seed)
    if "maps" in only:
        bench_maps_call(min(args.steps, 3000), args.seed)
    if "terms" in only:
        bench_reward_terms(args.seed)
    if "update" in only:
        bench_update_cost([int(s) for s in args.ppo_sizes.split(",")])
    if "ppo" in only:
        bench_ppo_speed(args.ppo_steps, args.seed, [int(s) for s in args.ppo_sizes.split(",")])
    if "smoke" in only:
        bench_smoke(args.smoke_steps, args.smoke_episode, args.seed)


if __name__ == "__main__":
    main()
