"""Evaluating policies on a :class:`tools.rl.SortingParallelEnv`: PC over an episode, STC, TWC.

A policy is any callable ``policy(observations, infos) -> actions`` (dicts by
agent), as :func:`tools.rl.behaviour_policy` returns.  The metrics are the
trial's (``tools.metrics``), from the PC recorded every ``every`` steps.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from tools.metrics import steps_to_completion, time_weighted_completion


@dataclass(frozen=True)
class Episode:
    """One evaluated episode.

    Attributes
    ----------
    seed : int
    steps : (K,) int
        The recorded steps (0, every, 2 * every, ..., and the last).
    pc : (K,) float
        Percentage completion at those steps.
    """

    seed: int
    steps: np.ndarray
    pc: np.ndarray

    @property
    def stc(self) -> int:
        """Steps to 50 % completion; -1 when the episode never reached it."""
        return steps_to_completion(self.steps.tolist(), self.pc.tolist())

    @property
    def twc(self) -> float:
        """Time-weighted completion (equation 7)."""
        return time_weighted_completion(self.steps.tolist(), self.pc.tolist())


def run_episode(
    env: Any,
    policy: Callable[[Mapping[str, Any], Mapping[str, Any]], Mapping[str, Any]],
    seed: int,
    *,
    every: int = 10,
) -> Episode:
    """Run one episode of ``env`` from ``seed`` to ``max_steps``, recording PC every ``every``."""
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    obs, infos = env.reset(seed=seed)
    first = env.possible_agents[0]
    steps, pc = [0], [infos[first]["pc"]]
    while env.agents:
        obs, _, _, truncations, infos = env.step(policy(obs, infos))
        step = infos[first]["step"]
        if step % every == 0 or truncations[first]:
            steps.append(step)
            pc.append(infos[first]["pc"])
    return Episode(seed=seed, steps=np.array(steps), pc=np.array(pc))


class RandomPolicy:
    """Uniform random actions in [-1, 1]^2 for every agent, from its own generator.

    ``reset_seed`` restarts the generator (call it with an episode's seed, so that
    the same seed gives the same episode)."""

    def __init__(self, env: Any, seed: int = 0) -> None:
        self.agents = list(env.possible_agents)
        self.rng = np.random.default_rng(seed)

    def reset_seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, observations: Mapping[str, Any], infos: Mapping[str, Any]) -> dict:
        if infos[self.agents[0]]["step"] == 0:
            self.reset_seed(int(infos[self.agents[0]]["seed"]))
        return {a: self.rng.uniform(-1.0, 1.0, 2) for a in self.agents if a in observations}


__all__ = ["Episode", "RandomPolicy", "run_episode"]
