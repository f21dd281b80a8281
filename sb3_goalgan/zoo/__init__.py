"""rl-zoo3 integration: YAML-configured runs of goalGAIL and Goal GAN (``zoo_configs/``), through rl-zoo3 itself.

``python -m sb3_goalgan.zoo train|enjoy|plots ...`` (or the ``sb3-goalgan`` console script); see
:mod:`sb3_goalgan.zoo.launcher`. Importing this package is cheap; ``rl_zoo3`` (which patches Gymnasium's
``TimeLimit`` globally) is imported only when a command runs or :func:`register` is called.
"""

from typing import Any

__all__ = ["register", "train", "enjoy", "plots", "main"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from sb3_goalgan.zoo import launcher

        return getattr(launcher, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
