"""Whole multiples of a time or space step (never silently rounded)."""

from __future__ import annotations


def whole_multiple(total: float, step: float) -> int | None:
    """``total / step`` if it is a whole number (to 1e-9 relative), else None."""
    ratio = total / step
    n = round(ratio)
    return n if abs(ratio - n) <= 1e-9 * max(1.0, abs(ratio)) else None
