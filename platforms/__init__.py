"""Platforms: the simulated arena and real robots behind one small interface."""

from platforms.base import Platform

__all__ = ["Platform"]
