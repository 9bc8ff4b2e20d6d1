# PPO hyperparameters by env id, in RL Zoo's format. Keys other than the run settings
# (n_envs, n_timesteps, policy, normalize, env_kwargs, vec_env, eval_freq, eval_episodes,
# checkpoint_freq, target_return) are PPO's own arguments; "lin_X" is a schedule that falls
# linearly from X to 0 over training.
robolab/CartPole-v0:
  n_envs: 8
  n_timesteps: 50000
  policy: MlpPolicy
  n_steps: 32
  batch_size: 256
  gae_lambda: 0.8
  gamma: 0.98
  n_epochs: 20
  ent_coef: 0.0
  learning_rate: lin_0.001
  clip_range: lin_0.2

# RL Zoo's CartPole-v1 settings plus observation normalisation (RL Zoo normalises its
# continuous pendulums): without it the policy reached 500 and then fell to ~140 within
# 10,000 steps on seed 0; with it every evaluation from 10,000 to 50,000 steps scored 500.
robolab/CartPoleContinuous-v0:
  n_envs: 8
  n_timesteps: 50000
  policy: MlpPolicy
  normalize: true
  n_steps: 64
  batch_size: 256
  gae_lambda: 0.9
  gamma: 0.98
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: lin_0.001
  clip_range: lin_0.2

robolab/CartPoleSwingup-v0:
  n_envs: 8
  n_timesteps: 300000
  policy: MlpPolicy
  normalize: true
  n_steps: 256
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 10
  learning_rate: 0.0003

robolab/Cleaner-v0:
  n_envs: 4
  n_timesteps: 1000000
  policy: MlpPolicy
  normalize: true
  n_steps: 512
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.995
  n_epochs: 10
  ent_coef: 0.001
  learning_rate: 0.0003
  policy_kwargs: "dict(net_arch=[128, 128])"

robolab/CleanerDiscrete-v0:
  n_envs: 4
  n_timesteps: 200000
  policy: MlpPolicy
  normalize: true
  n_steps: 128
  batch_size: 128
  gamma: 0.99
  learning_rate: 0.0003

robolab/GridRoom-v0:
  n_envs: 8
  n_timesteps: 100000
  policy: MlpPolicy
  n_steps: 128
  batch_size: 256
  gamma: 0.99
  ent_coef: 0.01
  learning_rate: 0.0003

# The learning cleaner: Dict observation (multi-scale maps + vector) through the small
# scale-grouped CNN of training/deep/extractors.py. No VecNormalize: the maps are uint8 images
# that SB3 scales itself and the vector is already in [-1, 1]. Needs deep.py to resolve a
# features_extractor_class given as 'module:Class' (robolab.training.deep.extractors.resolve_class).
robolab/CleanerMaps-v0:
  n_envs: 4
  n_timesteps: 3000000
  policy: MultiInputPolicy
  n_steps: 512
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.995
  n_epochs: 10
  ent_coef: 0.001
  learning_rate: 0.0003
  policy_kwargs: "dict(features_extractor_class='robolab.training.deep.extractors:MapsExtractor', net_arch=[128, 128])"

# The learned cleaner (the README's headline): tile moves, trained on generated rooms in the
# kinematic twin (the same env without physics, about 25x faster: a tile move's clock and
# reward as MuJoCo's within 1 %, measured on the exact walks of seed-room-a and seed-office),
# evaluated and chosen in MuJoCo on generated rooms (never a built-in: those are the test rooms).
robolab/CleanerTiles-v0:
  n_envs: 8
  n_timesteps: 1000000
  policy: MultiInputPolicy
  env_kwargs: {layout: random}
  # Training episodes end after 500 moves (the test rooms' exact walks take 32 to 140).
  train_env_kwargs: {dynamics: kinematic, max_episode_steps: 500}
  # The mode of an early policy can bump a wall for ever (seen: 300 of 400 moves); sampled,
  # the same policy covered those rooms. Evaluations sample (seeded).
  deterministic: false
  eval_freq: 100000
  eval_episodes: 5
  # The same five generated rooms at every evaluation: the best model is the best policy,
  # not the easiest draw.
  eval_same_episodes: true
  checkpoint_freq: 100000
  n_steps: 128
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 4
  ent_coef: 0.01
  learning_rate: 0.0003
  policy_kwargs: "dict(features_extractor_class='robolab.training.deep.extractors:MapsExtractor', net_arch=[128, 128])"

# The team of cleaners: one policy shared by every robot (SuperSuit turns the
# PettingZoo ParallelEnv into an SB3 VecEnv of n_envs x robots slots; timesteps count every
# robot's). Short episodes (max_steps 600: 30 s) so that a brief run sees many. Evaluations
# (training/deep/run.py's team evaluation: the team's return, success and coverage) play whole
# team episodes one after another: an episode of 600 steps took 1.0 to 2.0 CPU s (1.67 on
# average over 8) and training 416 timesteps a CPU s (two pairs of runs of 4,096 and 8,192
# timesteps of this config, 2 evaluation episodes timed in each run), so 2 episodes every
# 10,000 timesteps are 12 % of a run's CPU (14 % at the slowest episode). The same two
# episodes each time: the best model is the best policy, not the kindest noise.
robolab/TeamCleaner-v0:
  n_envs: 2
  n_timesteps: 50000
  policy: MlpPolicy
  normalize: true
  eval_freq: 10000
  eval_episodes: 2
  eval_same_episodes: true
  env_kwargs:
    robots: 2
    layout: seed-room-a
    max_steps: 600
  n_steps: 256
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 10
  ent_coef: 0.001
  learning_rate: 0.0003
  policy_kwargs: "dict(net_arch=[128, 128])"

# The team on tile moves: every robot sees exactly what CleanerTiles-v0's robot
# sees, so the team starts from the shipped single cleaner's policy (init_from: its
# parameters, not its optimiser) and PPO shares one policy between the robots (n_envs teams
# x 2 robots = 8 slots, CleanerTiles-v0's 8 envs). As CleanerTiles-v0: generated rooms,
# trained in the kinematic twin, evaluated (robolab evaluate RUN) in MuJoCo. A team of 2
# needs about half the moves: training episodes end after 300 team steps. A lower learning
# rate than from scratch, so that the first updates do not undo the start (a choice, not
# measured against 0.0003).
robolab/TeamCleanerTiles-v0:
  n_envs: 4
  n_timesteps: 300000
  policy: MultiInputPolicy
  init_from: models/pretrained/cleaner
  env_kwargs: {robots: 2, layout: random}
  train_env_kwargs: {dynamics: kinematic, max_episode_steps: 300}
  deterministic: false
  # Evaluated in MuJoCo (env_kwargs) on the same three generated rooms every 25,000
  # timesteps: the best model is the best policy, not the easiest draw.
  eval_freq: 25000
  eval_episodes: 3
  eval_same_episodes: true
  checkpoint_freq: 25000
  n_steps: 128
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 4
  ent_coef: 0.01
  learning_rate: 0.0001
  policy_kwargs: "dict(features_extractor_class='robolab.training.deep.extractors:MapsExtractor', net_arch=[128, 128])"
