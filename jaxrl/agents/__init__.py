"""Deep RL agents. Each learner module has a frozen ``*Config``, ``make_train(config, env,
env_params) -> Trainer`` and ``make_policy(config, env, env_params) -> act``; see
:mod:`jaxrl.algorithms` for the registry by name. Shared pieces: :mod:`.spaces` (observation
encoding), :mod:`.optim` (optimizer, gradient step), :mod:`.on_policy` (the rollout loop of
REINFORCE, A2C, PPO and PQN), :mod:`.off_policy` (the replay loop), :mod:`.budget` (their
configs' ``num_updates``)."""

__all__ = ["a2c", "ddpg", "dqn", "ppo", "pqn", "reinforce", "sac", "td3"]
