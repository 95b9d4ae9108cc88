"""Section ``mjx_seeds``: see :mod:`experiments.bench.mjx_ppo`."""

from experiments.bench.common import section_main
from experiments.bench.mjx_ppo import run_seeds

if __name__ == "__main__":
    section_main("mjx_seeds", run_seeds)
