# TD3 hyperparameters by env id (RL Zoo's format; see ppo.yaml). TD3 needs a continuous
# action space.
robolab/CartPoleContinuous-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  learning_starts: 1000
  learning_rate: 0.001
  train_freq: 4
  gradient_steps: 4
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"

robolab/CartPoleSwingup-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  learning_starts: 1000
  train_freq: 4
  gradient_steps: 4
  noise_type: normal
  noise_std: 0.2

robolab/Cleaner-v0:
  n_timesteps: 300000
  policy: MlpPolicy
  learning_starts: 5000
  noise_type: normal
  noise_std: 0.2
  normalize: true
