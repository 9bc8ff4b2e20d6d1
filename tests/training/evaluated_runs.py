"""Hand-written evaluated run directories, as robolab.training.runs writes them, for the tests of
``robolab compare`` (test_stats, test_compare_plots)."""

import yaml

EVAL_HEAD = "episode,timesteps,mean_return,std_return,success_rate,mean_coverage,wall_time"


def write_run(root, algo, seed, returns, *, env="robolab/CartPole-v0", every=1000, **config):
    """A run directory as robolab.training.runs writes it, with ``returns`` as its evaluations."""
    run = root / f"{env.split('/')[-1]}__{algo}__{seed}__x"
    run.mkdir(parents=True)
    settings = {"env": env, "algo": algo, "seed": seed, "target_return": 475.0} | config
    (run / "config.yaml").write_text(yaml.safe_dump(settings))
    lines = [EVAL_HEAD] + [
        f"{25 * (k + 1)},{every * (k + 1)},{r},1.0,0.0,,0.1" for k, r in enumerate(returns)
    ]
    (run / "eval.csv").write_text("\n".join(lines) + "\n")
    return run


LEVELS = {"q-learning": 400.0, "sarsa": 300.0, "expected-sarsa": 450.0}
