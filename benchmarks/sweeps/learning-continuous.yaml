# The README's learning table, deep rows on the continuous cart-pole: PPO, SAC and TD3, 10
# seeds, the settings of training/configs/deep/. Run:
# robolab sweep benchmarks/sweeps/learning-continuous.yaml
env: robolab/CartPoleContinuous-v0
algo: [ppo, sac, td3]
seeds: 10
