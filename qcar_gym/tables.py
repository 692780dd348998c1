"""Plain-text tables for terminals without rich."""

from __future__ import annotations

from collections.abc import Sequence


def plain_table(title: str, columns: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """An aligned table: title, header, rule, rows (first column left, the others right)."""
    widths = [max(len(str(c)), *(len(r[i]) for r in rows)) for i, c in enumerate(columns)]

    def fmt(cells: Sequence[str]) -> str:
        return "  ".join(
            str(c).ljust(w) if i == 0 else str(c).rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    lines = [title, fmt(columns), "  ".join("-" * w for w in widths), *(fmt(r) for r in rows)]
    return "\n".join(lines) + "\n"
