"""``formation/Follower-v0``: one follower learns, the other robots run a supervisor (a Gymnasium environment)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from formation.envs.config import EnvConfig, Setup, setup
from formation.envs.core import Episodes
from formation.envs.observe import OWN, SLOT, obs_size

__all__ = ["FollowerEnv", "action_space", "observation_space", "one_info"]

_ROW = np.zeros(1, dtype=np.int64)


def observation_space(s: Setup) -> spaces.Box:
    """One learner's observation space, float64: the heading error in ``[-pi, pi]``, the slots' presence in
    ``[0, 1]``, distances and speeds unbounded (``docs/envs.md``)."""
    n = obs_size(s.slots)
    low, high = np.full(n, -np.inf), np.full(n, np.inf)
    low[2], high[2] = -np.pi, np.pi
    present = OWN + SLOT * np.arange(s.slots)
    low[present], high[present] = 0.0, 1.0
    return spaces.Box(low, high, shape=(n,), dtype=np.float64)


def action_space(s: Setup) -> spaces.Box:
    """One learner's action space: ``(v, omega)``, ``[-1, 1]^2`` scaled by ``limits``, or in physical units."""
    low, high = s.bounds
    return spaces.Box(low, high, shape=(2,), dtype=np.float64)


def one_info(facts: dict[str, np.ndarray], b: int, j: int) -> dict[str, Any]:
    """The ``info`` of learner ``j`` of episode ``b``: floats, bools and ``(2,)`` arrays, all fresh."""
    out: dict[str, Any] = {}
    for key, x in facts.items():
        v = x[b] if x.ndim == 1 else x[b, j]
        out[key] = v.copy() if v.ndim else v.item()
    return out


class FollowerEnv(gym.Env[np.ndarray, np.ndarray]):
    """One follower learns; the reference and the other followers run a supervisor (``docs/envs.md``).

    Parameters
    ----------
    render_mode : None
        Nothing is rendered (save a run and use ``formation animate``).
    **options
        The fields of :class:`~formation.envs.config.EnvConfig`: ``scenario``,
        ``supervisor``, ``learner``, ``starts``, ``limits``, ``normalize``,
        ``shield``, ...

    Examples
    --------
    >>> import gymnasium as gym
    >>> import formation.envs
    >>> env = gym.make("formation/Follower-v0", starts="random", shield=True)
    >>> obs, info = env.reset(seed=1)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012  (Gymnasium's convention)

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        if render_mode is not None:
            raise ValueError(f"formation.envs: render_mode: expected None (nothing is rendered), got {render_mode!r}")
        self.setup = setup(EnvConfig(**options))
        self.episodes = Episodes(self.setup, 1)
        self.observation_space = observation_space(self.setup)
        self.action_space = action_space(self.setup)
        self._running = False

    @property
    def learner(self) -> str:
        """The learning follower's name."""
        return self.setup.names[0]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: the scenario's start, or one drawn from this environment's generator."""
        super().reset(seed=seed)
        self.episodes.reset(_ROW, [self.np_random])
        self._running = True
        return self.episodes.observations()[0, 0], one_info(self.episodes.facts(), 0, 0)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the learner's action for one step ``dt``; the other robots follow the supervisor."""
        if not self._running:
            raise RuntimeError("formation.envs: step() before reset() or after the episode ended; call reset()")
        out = self.episodes.step(_ROW, self.setup.command(action)[None, None])
        terminated, truncated = bool(out.terminated[0]), bool(out.truncated[0])
        self._running = not (terminated or truncated)
        info = one_info({**self.episodes.facts(), **out.facts()}, 0, 0)
        return self.episodes.observations()[0, 0], float(out.reward[0, 0]), terminated, truncated, info
