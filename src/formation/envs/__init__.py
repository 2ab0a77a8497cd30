"""Gymnasium and PettingZoo environments on the simulator (``docs/envs.md``).

``pip install 'formation-control[envs]'`` installs what they need; ``import
formation`` never imports them.

* :class:`FollowerEnv`, registered as ``formation/Follower-v0``: one follower
  learns its ``(v, omega)`` command, the others run a supervisor (default
  ``proposed``);
* :class:`FollowerVectorEnv`: ``num_envs`` of those stepped as one batch
  (``gymnasium.make_vec("formation/Follower-v0", num_envs=B,
  vectorization_mode="vector_entry_point")``);
* :class:`FollowersParallelEnv`: every follower an agent (PettingZoo
  ``ParallelEnv``, needs ``pettingzoo``).

Options (scenario, supervisor, learner, random starts, limits, shield,
rewards) are the fields of :class:`EnvConfig`.
"""

from __future__ import annotations

from typing import Any

from formation.errors import MissingPackageError, install_line

try:
    import gymnasium
except ImportError as err:  # pragma: no cover - depends on the installation
    raise MissingPackageError(
        f"formation.envs needs gymnasium ({err}); install it with: {install_line('envs')}"
    ) from None

from formation.envs.config import DEFAULT_LIMITS, EnvConfig, RewardWeights
from formation.envs.follower import FollowerEnv
from formation.envs.vector import FollowerVectorEnv

__all__ = ["DEFAULT_LIMITS", "ENV_ID", "EnvConfig", "FollowerEnv", "FollowerVectorEnv", "FollowersParallelEnv",
           "RewardWeights"]

#: The Gymnasium id of :class:`FollowerEnv` (and, as its vector entry point, :class:`FollowerVectorEnv`).
ENV_ID = "formation/Follower-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="formation.envs.follower:FollowerEnv",
        vector_entry_point="formation.envs.vector:FollowerVectorEnv",
    )


def __getattr__(name: str) -> Any:
    """:class:`FollowersParallelEnv` is imported on first use (it needs ``pettingzoo``)."""
    if name == "FollowersParallelEnv":
        try:
            from formation.envs.parallel import FollowersParallelEnv
        except ImportError as err:
            if "pettingzoo" not in str(err):
                raise
            raise MissingPackageError(f"formation.envs.FollowersParallelEnv needs pettingzoo ({err}); install it "
                                      f"with: {install_line('envs')}") from None
        return FollowersParallelEnv
    raise AttributeError(f"module 'formation.envs' has no attribute {name!r}")
