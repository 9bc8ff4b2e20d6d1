# A2C hyperparameters by env id (RL Zoo's format; see ppo.yaml).
robolab/CartPole-v0:
  n_envs: 8
  n_timesteps: 100000
  policy: MlpPolicy
  ent_coef: 0.0

robolab/CartPoleContinuous-v0:
  n_envs: 8
  n_timesteps: 100000
  policy: MlpPolicy
  ent_coef: 0.0
  normalize: true

robolab/CartPoleSwingup-v0:
  n_envs: 8
  n_timesteps: 300000
  policy: MlpPolicy
  normalize: true

robolab/Cleaner-v0:
  n_envs: 4
  n_timesteps: 1000000
  policy: MlpPolicy
  normalize: true

robolab/CleanerDiscrete-v0:
  n_envs: 4
  n_timesteps: 200000
  policy: MlpPolicy
  normalize: true

robolab/GridRoom-v0:
  n_envs: 8
  n_timesteps: 100000
  policy: MlpPolicy
