env: robolab/CleanerTiles-v0
algo: ppo
seed: 1
n_envs: 8
n_timesteps: 1000000
policy: MultiInputPolicy
normalize: false
env_kwargs:
  layout: random
  obstacles: seen
train_env_kwargs:
  dynamics: kinematic
  max_episode_steps: 500
max_episode_steps: null
vec_env: dummy
eval_freq: 100000
eval_episodes: 5
deterministic: false
eval_same_episodes: true
checkpoint_freq: 100000
keep_checkpoints: 3
target_return: null
noise_type: null
noise_std: 0.1
torch_threads: 1
env_wrapper: null
init_from: null
algo_kwargs:
  n_steps: 128
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 4
  ent_coef: 0.01
  learning_rate: 0.0003
  policy_kwargs: dict(features_extractor_class='robolab.training.deep.extractors:MapsExtractor',
    net_arch=[128, 128])
