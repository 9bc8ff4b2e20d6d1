# DQN hyperparameters by env id (RL Zoo's format; see ppo.yaml). DQN needs a discrete
# action space.
robolab/CartPole-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  learning_rate: 0.0023
  batch_size: 64
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  target_update_interval: 10
  train_freq: 256
  gradient_steps: 128
  exploration_fraction: 0.16
  exploration_final_eps: 0.04
  policy_kwargs: "dict(net_arch=[256, 256])"

robolab/CleanerDiscrete-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  learning_rate: 0.0005
  buffer_size: 50000
  learning_starts: 1000
  exploration_fraction: 0.3
  normalize: true

robolab/GridRoom-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 50000
  learning_starts: 1000
  exploration_fraction: 0.3
