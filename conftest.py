"""Collection rules for the whole repository (the tests' fixtures are in tests/conftest.py)."""

from __future__ import annotations

import importlib.util

collect_ignore_glob = []
if importlib.util.find_spec("gymnasium") is None or importlib.util.find_spec("pettingzoo") is None:
    # tools/rl needs the learning environments' dependencies (the test and rl extras);
    # without them its doctests cannot be imported, and tests/test_rl.py skips itself.
    collect_ignore_glob.append("tools/rl/*")
if importlib.util.find_spec("stable_baselines3") is None:
    collect_ignore_glob.append("tools/rl/sb3.py")
