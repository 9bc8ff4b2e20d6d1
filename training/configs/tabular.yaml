# Hyperparameters of the tabular learners by env id (the layout of RL Zoo's files).
# Every key is a field of robolab.training.config.TabularConfig; `robolab train ... key=value`
# overrides any of them (nested keys with dots: env_kwargs.layout=seed-room-b).
# `algos:` holds per-algorithm overrides. A run keeps its best greedy evaluation as
# q_table_best.npz (what `robolab evaluate` / `render` use; --final for q_table.npz), so
# eval_every / eval_episodes decide how well "best" is chosen.

robolab/CartPole-v0:
  episodes: 1000
  gamma: 0.99
  alpha: 0.2
  epsilon: 1.0
  epsilon_end: 0.01
  epsilon_schedule: exponential
  epsilon_decay: 0.99
  # 3 x 6 x 3 x 12 bins of [x, theta, x_dot, theta_dot]. Constant-alpha Q-learning on
  # these bins peaks early and then drifts (seed 0: greedy 500 at episode 150, 138 at
  # 1000), so the run's value is its best evaluation: every 25 episodes, 20 greedy episodes
  # on seeds 10**6 + ... (never robolab evaluate's 0..99). Measured (benchmarks/tabular.py):
  # the README's command then gives 500 over 100 episodes on each of seeds 0-4, and every
  # evaluation that read 500 on its 20 episodes also read 500 on evaluate's 100 (17 of 17);
  # the evaluations cost about as many steps as training (127k vs 129k for seed 0).
  bins: {low: [-2.4, -0.21, -2.0, -2.0], high: [2.4, 0.21, 2.0, 2.0], bins: [3, 6, 3, 12]}
  eval_every: 25
  eval_episodes: 20
  checkpoint_every: 100

robolab/CartPoleContinuous-v0:
  episodes: 1000
  gamma: 0.99
  alpha: 0.2
  epsilon_decay: 0.99
  action_levels: 2
  bins: {low: [-2.4, -0.21, -2.0, -2.0], high: [2.4, 0.21, 2.0, 2.0], bins: [3, 6, 3, 12]}
  eval_every: 25

robolab/GridRoom-v0:
  # The maze's goal task by default; env_kwargs.task=coverage takes the tasks.coverage
  # settings below (on top of these, under any --config or key=value).
  episodes: 2000
  gamma: 1.0
  alpha: 0.5
  epsilon: 1.0
  epsilon_end: 0.01
  epsilon_schedule: exponential
  epsilon_decay: 0.999
  env_kwargs: {layout: seed-maze, task: goal, observation: position}
  max_episode_steps: 300
  eval_every: 250
  eval_episodes: 1
  tasks:
    coverage:
      # Room cleaning in the fewest moves. Other algorithms: the frontier observation.
      env_kwargs: {layout: seed-room-a, observation: frontier}
      algos:
        q-learning:
          # Q-learning on the visited mask (the Markov state) with Dyna planning on the map
          # the robot learns as it moves (training/tabular/dyna.py). Values start below every return
          # (q_init) so planned values always win; moves are deterministic, so the step size
          # is 1. The greedy walk (one episode: it is deterministic) is evaluated every 10.
          env_kwargs: {observation: visited}
          planning: dyna
          episodes: 300
          alpha: 1.0
          q_init: -1000.0
          epsilon: 0.1
          epsilon_end: 0.1
          epsilon_schedule: constant
          max_episode_steps: 1000
          eval_every: 10
          eval_episodes: 1

robolab/CleanerDiscrete-v0:
  episodes: 300
  gamma: 0.98
  alpha: 0.3
  epsilon: 1.0
  epsilon_end: 0.05
  epsilon_decay: 0.99
  max_episode_steps: 200
  eval_every: 50
  eval_episodes: 1

robolab/TeamGrid-v0:
  # Independent Q-learning (training/tabular/team.py): one table per robot, the teammates
  # part of its world. Each robot observes GridRoom's frontier code of its own tile on the
  # team's shared cleaned mask (which way the nearest uncleaned tile is, and its four
  # neighbours' status) times its teammates' tiles: the frontier generalises over the 2**n
  # masks that the visited mask would make separate states, and the teammates' tiles let a
  # robot learn to make way and to head elsewhere than its teammate.
  episodes: 3000
  gamma: 1.0
  alpha: 0.5
  epsilon: 1.0
  epsilon_end: 0.01
  epsilon_schedule: exponential
  epsilon_decay: 0.998
  env_kwargs: {robots: 2, layout: seed-room-a, observation: frontier, teammates: true}
  max_episode_steps: 300
  eval_every: 50
  eval_episodes: 1
