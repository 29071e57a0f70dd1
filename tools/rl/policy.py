"""Any registered behaviour as a policy for :class:`tools.rl.SortingParallelEnv`.

The policy holds one behaviour per robot, built as the trial loop builds them,
with the trial's random generators for the episode's seed.  Each step it gives
each robot's behaviour that robot's own platform ``Observation`` (from
``infos[agent]["observation"]``, the one a behaviour gets in the trial loop) and
turns the command into an action.  It never reads the world, so an episode
driven by it is the trial: with the same config and seed, the PC at every step
equals ``metrics.csv``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from behaviours import BehaviourContext, make_behaviour
from tools.rl.world import action_from_command
from tools.trial import trial_generators
from visionmap.geometry import ARENA_WIDTH_M

Policy = Callable[[Mapping[str, Any], Mapping[str, Mapping[str, Any]]], dict[str, np.ndarray]]


class BehaviourPolicy:
    """A registered behaviour driving every agent of a :class:`SortingParallelEnv`.

    Parameters
    ----------
    env : SortingParallelEnv
    name : str
        A registered behaviour (``cachecons behaviours`` lists them).
    **params
        The behaviour's parameters (``behaviour.params`` of a trial config).

    Raises
    ------
    tools.config.ConfigError
        For an unknown behaviour or a bad parameter, as a trial config would.
    """

    def __init__(self, env: Any, name: str, **params: Any) -> None:
        from tools.config import config_from_dict

        cfg = env.config.trial
        config_from_dict({**cfg.to_dict(), "behaviour": {"name": name, "params": params}})
        self.agents = list(env.possible_agents)
        arena_w = ARENA_WIDTH_M * cfg.arena.scale
        colours = cfg.colour_names()
        self.behaviours = [
            make_behaviour(
                name,
                params,
                context=BehaviourContext(colours=colours, arena_width_m=arena_w, robot_index=i),
            )
            for i in range(len(self.agents))
        ]
        self._rngs: list[np.random.Generator] = []

    def __call__(
        self, observations: Mapping[str, Any], infos: Mapping[str, Mapping[str, Any]]
    ) -> dict[str, np.ndarray]:
        """The actions of this step, by agent (a new episode starts at ``step`` 0)."""
        first = infos[self.agents[0]]
        if first["step"] == 0 or not self._rngs:
            if first["step"] != 0:
                raise RuntimeError(
                    "behaviour_policy: the episode was already running when the policy "
                    "first acted; build the policy before reset()"
                )
            for b in self.behaviours:
                b.reset()
            self._rngs = trial_generators(int(first["seed"]), len(self.agents))[0]
        actions = {}
        for agent, b, rng in zip(self.agents, self.behaviours, self._rngs, strict=True):
            if agent in observations:
                actions[agent] = action_from_command(b.step(infos[agent]["observation"], rng))
        return actions

    def reports(self) -> list[Any]:
        """Each behaviour's report (state, cache points), as the trial loop records them."""
        return [b.report() for b in self.behaviours]


def behaviour_policy(env: Any, name: str, **params: Any) -> BehaviourPolicy:
    """Turn the registered behaviour ``name`` into a policy for ``env``.

    Returns a callable ``policy(observations, infos) -> actions`` (dicts by agent).

    Examples
    --------
    A trial, as an episode (``cachecons trial`` with the same config and seed
    records the same PC)::

        env = SortingParallelEnv(pucks={"count": 10}, max_steps=500)
        policy = behaviour_policy(env, "cachecons")
        obs, infos = env.reset(seed=3)
        while env.agents:
            obs, rewards, terms, truncs, infos = env.step(policy(obs, infos))
    """
    return BehaviourPolicy(env, name, **params)


__all__ = ["BehaviourPolicy", "Policy", "behaviour_policy"]
