"""Section ``mjx_ppo_humanoid``: see :mod:`experiments.bench.mjx_ppo`."""

from experiments.bench.common import section_main
from experiments.bench.mjx_ppo import run_ppo_humanoid

if __name__ == "__main__":
    section_main("mjx_ppo_humanoid", run_ppo_humanoid)
