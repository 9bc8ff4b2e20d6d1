# The README's learning table, deep rows on the discrete cart-pole: PPO, DQN and A2C, 10 seeds,
# the settings of training/configs/deep/. Run: robolab sweep benchmarks/sweeps/learning-deep.yaml
env: robolab/CartPole-v0
algo: [ppo, dqn, a2c]
seeds: 10
