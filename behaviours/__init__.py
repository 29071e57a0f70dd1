"""Sorting behaviours as finite-state machines, and the platform-behaviour contract."""

from behaviours.contract import STOP, Command, Observation

__all__ = ["STOP", "Command", "Observation"]
