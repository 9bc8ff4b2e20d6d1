# SAC hyperparameters by env id (RL Zoo's format; see ppo.yaml). SAC needs a continuous
# action space.
robolab/CartPoleContinuous-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  learning_starts: 1000
  learning_rate: 0.001
  batch_size: 256
  train_freq: 4
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64])"

robolab/CartPoleSwingup-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  learning_starts: 1000
  learning_rate: 0.001
  batch_size: 256
  train_freq: 4
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[128, 128])"

robolab/Cleaner-v0:
  n_timesteps: 300000
  policy: MlpPolicy
  learning_starts: 5000
  batch_size: 256
  gamma: 0.99
  normalize: true
  policy_kwargs: "dict(net_arch=[128, 128])"
