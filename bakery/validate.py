"""Parameter validators shared by ops and commands: they name the bad parameter and the
allowed values."""

from __future__ import annotations

from bakery.errors import UsageError


def check_choice(name: str, value, allowed) -> None:
    """Raise :class:`UsageError` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise UsageError(f"unknown {name} '{value}'", hint=f"use one of {', '.join(allowed)}")
