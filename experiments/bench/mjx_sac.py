"""Section ``mjx_sac``: see :mod:`experiments.bench.mjx_ppo`."""

from experiments.bench.common import section_main
from experiments.bench.mjx_ppo import run_sac

if __name__ == "__main__":
    section_main("mjx_sac", run_sac)
