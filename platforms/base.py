"""The platform interface every platform implements."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from behaviours.contract import Command, Observation


@runtime_checkable
class Platform(Protocol):
    """A world of robots that can be observed and driven, one control step at a time.

    A platform is a context manager; ``close()`` releases its device or simulator.
    """

    n_robots: int

    def reset(self, seed: int) -> None:
        """Start a new trial from the state that ``seed`` determines."""

    def observe(self, robot_id: int) -> Observation:
        """Return robot ``robot_id``'s camera image and pose (where known)."""

    def act(self, robot_id: int, command: Command) -> None:
        """Set the command that robot ``robot_id`` executes during the next step."""

    def step(self) -> None:
        """Advance the world by one control step (0.214 s)."""

    def close(self) -> None:
        """Release all resources; the platform cannot be used afterwards."""

    def __enter__(self) -> Platform: ...

    def __exit__(self, *exc: object) -> None: ...
