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

# The learning cleaner (see ppo.yaml). A transition holds two 12 x 16 x 16 uint8 maps
# (6.1 kB): 100,000 of them take about 0.6 GB.
robolab/CleanerMaps-v0:
  n_timesteps: 3000000
  policy: MultiInputPolicy
  learning_starts: 5000
  buffer_size: 100000
  batch_size: 256
  gamma: 0.99
  policy_kwargs: "dict(features_extractor_class='robolab.training.deep.extractors:MapsExtractor', net_arch=[128, 128])"
