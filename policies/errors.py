"""Errors of the policy code, rooted in :class:`semgrasp_env.errors.SemGraspError`."""

from __future__ import annotations

from semgrasp_env.errors import ConfigError, SemGraspError

__all__ = ["ConfigError", "PolicyFileError"]


class PolicyFileError(SemGraspError):
    """A policy (model zip, normalisation statistics, metadata) is missing or unreadable."""
