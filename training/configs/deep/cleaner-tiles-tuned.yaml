# The known-map tile cleaner, fine-tuned towards its mode (robolab train --env
# robolab/CleanerTiles-v0 --algo ppo --config training/configs/deep/cleaner-tiles-tuned.yaml):
# over ppo.yaml's CleanerTiles-v0 entry, from the shipped policy (1,000,448 timesteps) for
# 1,000,000 more (2.0 M in all, within the 3 M budget). The shipped policy's mode is faster
# than its samples where it does not loop (seed-room-a, 20 episodes: 63.5 s against 67.3 s to
# 95 %) but loops for good in 4 of 20 episodes on seed-office (0.674 coverage after 1000
# moves): its training rollouts sampled at entropy 0.01 broke the loops by chance, so no
# update ever paid for them. Here the rollouts stay near the mode (ent_coef 0.001), the
# evaluations and the best model take the mode (deterministic: true) on ten generated rooms,
# and a lower learning rate keeps the start.
init_from: models/pretrained/cleaner
n_timesteps: 1000000
deterministic: true
eval_episodes: 10
ent_coef: 0.001
learning_rate: 0.0001
