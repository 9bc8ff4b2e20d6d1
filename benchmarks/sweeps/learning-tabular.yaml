# The README's learning table, tabular rows: Q-learning and SARSA on the cart-pole, 10 seeds,
# the settings of training/configs/tabular.yaml (1000 episodes, greedy evaluations of 20
# episodes every 25). Run: robolab sweep benchmarks/sweeps/learning-tabular.yaml --workers 2
env: robolab/CartPole-v0
algo: [q-learning, sarsa]
seeds: 10
