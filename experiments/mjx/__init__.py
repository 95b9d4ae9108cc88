"""MJX locomotion experiments.

* :mod:`.configs`: brax's published PPO/SAC settings, converted to jaxrl configs;
* ``python -m experiments.mjx.train``: PPO over several seeds, curves, video, summary;
* ``python -m experiments.mjx.render``: a rollout rendered as a video and a frame strip.
"""

__all__: list[str] = []
