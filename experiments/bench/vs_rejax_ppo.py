"""Section ``rejax_ppo``: PPO on CartPole-v1 vs rejax (see :mod:`experiments.bench.vs_rejax`)."""

from experiments.bench.common import section_main
from experiments.bench.vs_rejax import run_ppo

if __name__ == "__main__":
    section_main("rejax_ppo", run_ppo)
