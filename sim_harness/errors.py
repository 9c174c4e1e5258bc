"""Errors a setting raises before an episode starts, shared by the harness's modules."""

from __future__ import annotations


class PerceptionUnavailable(RuntimeError):
    """A perception mode that cannot run in this installation."""


class HullUnavailable(RuntimeError):
    """A hull method this setting cannot build."""
