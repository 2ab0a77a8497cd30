"""Every follower an agent: a PettingZoo ``ParallelEnv`` on the same engine as ``formation/Follower-v0``."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from formation.envs.config import EnvConfig, setup
from formation.envs.core import Episodes
from formation.envs.follower import action_space, observation_space, one_info

__all__ = ["FollowersParallelEnv"]

_ROW = np.zeros(1, dtype=np.int64)


class FollowersParallelEnv(ParallelEnv[str, np.ndarray, np.ndarray]):
    """Every follower learns; agents are the followers' names (``docs/envs.md``).

    Observations, actions and rewards are those of
    :class:`~formation.envs.FollowerEnv`, one per agent. The supervisor
    still runs: each agent's ``info["supervisor_action"]`` is what it would
    command. An episode ends for all agents at once (``duration``, or a
    contact of any agent with ``terminate_on_contact``); then ``agents`` is empty.
    With ``shield`` the commands go through the priority safety filter
    down the whole chain, exactly as the supervisor ``<name>+filter`` does.

    Parameters
    ----------
    render_mode : None
    **options
        The fields of :class:`~formation.envs.config.EnvConfig` (``learner`` is not used).
    """

    metadata: dict[str, Any] = {"name": "formation_followers_v0", "render_modes": [],  # noqa: RUF012
                                "is_parallelizable": True}

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        if render_mode is not None:
            raise ValueError(f"formation.envs: render_mode: expected None (nothing is rendered), got {render_mode!r}")
        self.render_mode = None
        self.setup = setup(EnvConfig(**options), every_follower=True)
        self.episodes = Episodes(self.setup, 1)
        self.possible_agents: list[str] = list(self.setup.names)
        self.agents: list[str] = []
        self._obs_space = observation_space(self.setup)
        self._act_space = action_space(self.setup)
        N = self.setup.plant.N
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(N * 5,), dtype=np.float64)
        self._rng: np.random.Generator | None = None

    def observation_space(self, agent: str) -> spaces.Box:
        """The agent's observation space (one object for every agent and call, as PettingZoo requires)."""
        self._index(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        """The agent's action space (one object for every agent and call)."""
        self._index(agent)
        return self._act_space

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode: the scenario's start, or one drawn from this environment's generator."""
        if seed is not None or self._rng is None:
            self._rng = seeding.np_random(seed)[0]
        self.episodes.reset(_ROW, [self._rng])
        self.agents = list(self.possible_agents)
        facts = self.episodes.facts()
        return self._observations(), {a: one_info(facts, 0, j) for j, a in enumerate(self.possible_agents)}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[
        dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]]
    ]:
        """Apply every agent's action for one step ``dt`` (an action for each agent is required)."""
        if not self.agents:
            raise RuntimeError("formation.envs: step() before reset() or after the episode ended; call reset()")
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            wrong = f"missing {', '.join(missing)}" if missing else f"unknown {', '.join(map(str, extra))}"
            raise ValueError(f"formation.envs: actions: expected one for each agent "
                             f"({', '.join(self.agents)}); {wrong}")
        commands = self.setup.command(np.stack([np.asarray(actions[a], dtype=float) for a in self.agents]))
        out = self.episodes.step(_ROW, commands[None])
        facts = {**self.episodes.facts(), **out.facts()}
        names = self.possible_agents
        terminated, truncated = bool(out.terminated[0]), bool(out.truncated[0])
        obs = self._observations()
        if terminated or truncated:
            self.agents = []
        return (obs, {a: float(out.reward[0, j]) for j, a in enumerate(names)}, dict.fromkeys(names, terminated),
                dict.fromkeys(names, truncated), {a: one_info(facts, 0, j) for j, a in enumerate(names)})

    def state(self) -> np.ndarray:
        """The global state: every robot's pose ``(x, y, theta)`` then its ``(v, omega)`` over the last step, (5N,)."""
        g = self.episodes.g
        return np.concatenate([g.q[0].ravel(), g.u_prev[0].ravel()])

    def close(self) -> None:
        """Nothing to release."""

    def _observations(self) -> dict[str, np.ndarray]:
        obs = self.episodes.observations()[0]
        return {a: obs[j].copy() for j, a in enumerate(self.possible_agents)}

    def _index(self, agent: str) -> int:
        if agent not in self.possible_agents:
            raise KeyError(f"formation.envs: agent: expected one of {', '.join(self.possible_agents)}, got {agent!r}")
        return self.possible_agents.index(agent)
