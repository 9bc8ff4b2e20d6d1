# The unknown-map tile cleaner, continued on larger rooms (robolab train --env
# robolab/CleanerTiles-v0 --algo ppo --config training/configs/deep/cleaner-unknown-large.yaml
# --seed S init_from=RUN, RUN the same seed's run of ppo.yaml's recipe with
# env_kwargs.obstacles=seen): 1,000,000 timesteps more (2.0 M in all, within the 3 M budget)
# on generated rooms of 6 to 16 tiles a side instead of 6 to 12. The recipe's policy (seed 0,
# 20 episodes) cleans seed-room-a (0.967) but not seed-office (0.886 sampled, 13 of 20
# episodes to 95 %, 0.615 in its mode): seed-office's 14 x 12 interior is larger than any
# room the recipe trains on, and an unknown map has to be explored where the walls are. The
# evaluations (env_kwargs) draw from the same larger rooms.
init_from: null  # the same seed's obstacles=seen run: given on the command line
n_timesteps: 1000000
env_kwargs:
  layout: random
  obstacles: seen
  room_params: {max_size: 16}
learning_rate: 0.0001
