"""Deep RL agents. Each module has a frozen ``*Config`` and ``make_train(config, env,
env_params) -> Trainer``; see :mod:`jaxrl.algorithms` for the registry by name."""

__all__ = ["a2c", "ddpg", "dqn", "ppo", "pqn", "reinforce", "sac", "td3"]
