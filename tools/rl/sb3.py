"""Every robot as one slot of a stable-baselines3 ``VecEnv``: one policy, shared weights.

stable-baselines3 trains single-agent policies.  :class:`RobotsVecEnv` runs
``n_worlds`` :class:`tools.rl.SortingParallelEnv` s and shows each of their
robots to the learner as one environment of a vectorised batch, so a PPO
policy learns from every robot's experience and drives every robot.  When a
world's episode is truncated at ``max_steps``, its slots report ``done`` with
``TimeLimit.truncated`` (so PPO bootstraps the value instead of treating the
end as terminal), the final observation as ``terminal_observation``, and the
world starts its next episode.

Episode seeds: world ``w``'s ``k``-th episode uses ``seed_base + w * 100_000 + k``,
so training can keep clear of the seeds an evaluation uses.

Needs stable-baselines3 (the ``rl`` extra).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from tools.rl.envs import SortingParallelEnv

WORLD_SEED_STRIDE = 100_000


class RobotsVecEnv(VecEnv):
    """``n_worlds`` sorting worlds, each robot one slot (``n_worlds * robots`` slots).

    Parameters
    ----------
    n_worlds : int
    seed_base : int
        Seed of world 0's first episode (see the module docstring).
    **config
        As for :class:`tools.rl.SortingParallelEnv`.
    """

    def __init__(self, n_worlds: int = 1, *, seed_base: int = 0, **config: Any) -> None:
        if n_worlds < 1:
            raise ValueError(f"n_worlds must be >= 1, got {n_worlds}")
        self.worlds = [SortingParallelEnv(**config) for _ in range(n_worlds)]
        self.agents = list(self.worlds[0].possible_agents)
        first = self.agents[0]
        super().__init__(
            n_worlds * len(self.agents),
            self.worlds[0].observation_space(first),
            self.worlds[0].action_space(first),
        )
        self.seed_base = seed_base
        self._episodes = [0] * n_worlds
        self._obs: list[dict[str, dict[str, np.ndarray]]] = [{} for _ in self.worlds]
        self._actions: np.ndarray | None = None

    def _episode_seed(self, w: int) -> int:
        return self.seed_base + w * WORLD_SEED_STRIDE + self._episodes[w]

    def reset(self) -> dict[str, np.ndarray]:
        for w, world in enumerate(self.worlds):
            self._obs[w], _ = world.reset(seed=self._episode_seed(w))
        return self._batch(self._obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)

    def step_wait(self) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, list[dict]]:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        n = len(self.agents)
        rewards = np.zeros(self.num_envs, np.float32)
        dones = np.zeros(self.num_envs, bool)
        infos: list[dict[str, Any]] = []
        for w, world in enumerate(self.worlds):
            acts = {a: self._actions[w * n + i] for i, a in enumerate(self.agents)}
            obs, rew, _, trunc, info = world.step(acts)
            ended = trunc[self.agents[0]]
            for i, a in enumerate(self.agents):
                rewards[w * n + i] = rew[a]
                dones[w * n + i] = ended
                slot = {"pc": info[a]["pc"], "step": info[a]["step"]}
                if ended:
                    slot["terminal_observation"] = obs[a]
                    slot["TimeLimit.truncated"] = True
                infos.append(slot)
            if ended:
                self._episodes[w] += 1
                obs, _ = world.reset(seed=self._episode_seed(w))
            self._obs[w] = obs
        self._actions = None
        return self._batch(self._obs), rewards, dones, infos

    def _batch(self, per_world: list[dict[str, dict[str, np.ndarray]]]) -> dict[str, np.ndarray]:
        slots = [obs[a] for obs in per_world for a in self.agents]
        return {key: np.stack([s[key] for s in slots]) for key in slots[0]}

    def close(self) -> None:
        for world in self.worlds:
            world.close()

    # The rest of the VecEnv interface, over the worlds (one per slot's world).
    def _world_of(self, indices: int | Sequence[int] | None) -> list[SortingParallelEnv]:
        return [self.worlds[i // len(self.agents)] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: int | Sequence[int] | None = None) -> list[Any]:
        return [getattr(w, attr_name) for w in self._world_of(indices)]

    def set_attr(
        self, attr_name: str, value: Any, indices: int | Sequence[int] | None = None
    ) -> None:
        for w in self._world_of(indices):
            setattr(w, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: int | Sequence[int] | None = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        return [
            getattr(w, method_name)(*method_args, **method_kwargs) for w in self._world_of(indices)
        ]

    def env_is_wrapped(
        self, wrapper_class: type, indices: int | Sequence[int] | None = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


__all__ = ["RobotsVecEnv"]
