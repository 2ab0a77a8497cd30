"""``num_envs`` episodes of ``formation/Follower-v0`` stepped as one batch (a Gymnasium vector environment)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from formation.envs.config import EnvConfig, setup
from formation.envs.core import Episodes
from formation.envs.follower import action_space, observation_space

__all__ = ["FollowerVectorEnv"]


class FollowerVectorEnv(gym.vector.VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` follower episodes on the batched engine: one supervisor call a step for all of them.

    Sub-environment ``b`` behaves exactly as a :class:`~formation.envs.FollowerEnv`
    reset with seed ``seed + b`` (as Gymnasium's ``SyncVectorEnv`` seeds its
    copies), episode after episode. Finished sub-environments start again at
    the next call of :meth:`step` (``AutoresetMode.NEXT_STEP``: that call
    ignores their action and returns their first observation, reward 0).

    Parameters
    ----------
    num_envs : int
    render_mode : None
    **options
        The fields of :class:`~formation.envs.config.EnvConfig`.

    Examples
    --------
    >>> import gymnasium as gym
    >>> import formation.envs
    >>> envs = gym.make_vec("formation/Follower-v0", num_envs=8, vectorization_mode="vector_entry_point",
    ...                     starts="random")
    >>> obs, info = envs.reset(seed=1)          # obs: (8, D)
    """

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **options: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"formation.envs: num_envs: expected an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError(f"formation.envs: render_mode: expected None (nothing is rendered), got {render_mode!r}")
        self.setup = setup(EnvConfig(**options))
        self.num_envs = num_envs
        self.episodes = Episodes(self.setup, num_envs)
        self.single_observation_space = observation_space(self.setup)
        self.single_action_space = action_space(self.setup)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rngs: list[np.random.Generator] = []
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._started = False

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start every sub-environment: seed ``seed + b`` for sub-environment ``b`` (or one seed each from a list)."""
        super().reset(seed=seed if isinstance(seed, int) else None)
        B = self.num_envs
        if isinstance(seed, int):
            seeds: list[int | None] = [seed + b for b in range(B)]
        elif seed is None:
            seeds = [None] * B
        else:
            seeds = list(seed)
            if len(seeds) != B:
                raise ValueError(f"formation.envs: seed: expected {B} seeds (one a sub-environment), got {len(seeds)}")
        if not self._rngs:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        else:
            self._rngs = [r if s is None else seeding.np_random(s)[0] for r, s in zip(self._rngs, seeds, strict=True)]
        self.episodes.reset(np.arange(B), self._rngs)
        self._autoreset[:] = False
        self._started = True
        return self._observations(), self._info(self.episodes.facts(), None)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every sub-environment (those that finished at the last step start again instead)."""
        if not self._started:
            raise RuntimeError("formation.envs: step() before reset(); call reset()")
        B = self.num_envs
        commands = self.setup.command(actions)
        if commands.shape != (B, 2):
            raise ValueError(f"formation.envs: actions: expected shape ({B}, 2), got {np.shape(actions)}")
        again = np.flatnonzero(self._autoreset)
        if again.size:
            self.episodes.reset(again, [self._rngs[b] for b in again])
        rows = np.flatnonzero(~self._autoreset)
        reward = np.zeros(B)
        terminated = np.zeros(B, dtype=bool)
        truncated = np.zeros(B, dtype=bool)
        step_facts = None
        if rows.size:
            out = self.episodes.step(rows, commands[rows, None])
            reward[rows], terminated[rows], truncated[rows] = out.reward[:, 0], out.terminated, out.truncated
            step_facts = (rows, out.facts())
        self._autoreset = terminated | truncated
        return self._observations(), reward, terminated, truncated, self._info(self.episodes.facts(), step_facts)

    def _observations(self) -> np.ndarray:
        return self.episodes.observations()[:, 0]

    def _info(self, facts: dict[str, np.ndarray], step: tuple[np.ndarray, dict[str, np.ndarray]] | None
              ) -> dict[str, Any]:
        """Gymnasium's vector ``info``: an array per key over the sub-environments and its mask ``_key``."""
        B = self.num_envs
        info: dict[str, Any] = {}
        for key, x in facts.items():
            info[key] = x if x.ndim == 1 else x[:, 0]
            info["_" + key] = np.ones(B, dtype=bool)
        if step is not None:
            rows, more = step
            for key, x in more.items():
                v = x if x.ndim == 1 else x[:, 0]
                full = np.zeros((B, *v.shape[1:]), dtype=v.dtype)
                full[rows] = v
                mask = np.zeros(B, dtype=bool)
                mask[rows] = True
                info[key], info["_" + key] = full, mask
        return info
