"""Section ``mjx_sac_walker2d``: see :mod:`experiments.bench.mjx_ppo`."""

from experiments.bench.common import section_main
from experiments.bench.mjx_ppo import run_sac_walker2d

if __name__ == "__main__":
    section_main("mjx_sac_walker2d", run_sac_walker2d)
