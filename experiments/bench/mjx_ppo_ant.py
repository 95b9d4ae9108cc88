"""Section ``mjx_ppo_ant``: see :mod:`experiments.bench.mjx_ppo`."""

from experiments.bench.common import section_main
from experiments.bench.mjx_ppo import run_ppo_ant

if __name__ == "__main__":
    section_main("mjx_ppo_ant", run_ppo_ant)
