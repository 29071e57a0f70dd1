"""Learning to sort: Gymnasium and PettingZoo environments over the same platforms.

* ``gymnasium.make("cachecons/Sorting-v0", **config)``, or :class:`SortingEnv`:
  every robot, one shared policy (a leading robot axis on observations and
  actions).  The id is registered when this package is imported; in a process
  that has not imported it, ``gymnasium.make("tools.rl:cachecons/Sorting-v0")``
  imports it first (Gymnasium 1.x loads no plugins by itself).
* :class:`SortingParallelEnv`: a PettingZoo ``ParallelEnv``, one agent per robot.
* :func:`behaviour_policy`: any registered behaviour as a policy; an episode
  driven by it reproduces ``cachecons trial`` exactly.

``docs/rl.md`` documents the observations, actions, rewards and options.
These need ``gymnasium`` and ``pettingzoo`` (the ``rl`` extra, which also brings
stable-baselines3 and a CPU build of PyTorch for ``examples/train_ppo.py``).
"""

from __future__ import annotations

import gymnasium

from tools.rl.config import EnvConfig, env_config
from tools.rl.envs import SortingEnv, SortingParallelEnv
from tools.rl.policy import behaviour_policy
from tools.rl.world import action_from_command, command_from_action

ENV_ID = "cachecons/Sorting-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="tools.rl.envs:SortingEnv")

__all__ = [
    "ENV_ID",
    "EnvConfig",
    "SortingEnv",
    "SortingParallelEnv",
    "action_from_command",
    "behaviour_policy",
    "command_from_action",
    "env_config",
]
