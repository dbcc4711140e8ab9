"""CLI commands of this area (registered into the groups by :func:`register`)."""

from __future__ import annotations

from typing import Any

__all__ = ["register"]


def register(groups: dict[str, Any], top: Any) -> None:
    """Register this area's commands (none yet)."""
