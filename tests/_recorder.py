"""A supervisor that runs another and keeps every state it returns (the simulator's own stepping)."""

from __future__ import annotations

from typing import Any


class Recorder:
    """Wraps ``inner``; ``states`` holds the start state and every state its steps return, in order."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.states = inner, []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def init(self, plant: Any) -> Any:  # the simulator may build a start state more than once: keep the last
        self.states = [self.inner.init(plant)]
        return self.states[-1]

    def step(self, t: float, g: Any, state: Any, plant: Any) -> Any:
        u, new = self.inner.step(t, g, state, plant)
        self.states.append(new)
        return u, new
