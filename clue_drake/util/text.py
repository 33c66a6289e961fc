"""Plain-text output for people (``--json`` is for machines): nested figures as one
aligned two-column table. Hand-written: a dozen lines, where tabulate or rich would be a
new dependency for one layout."""

from __future__ import annotations


def _flatten(value, name: str, out: list) -> None:
    if isinstance(value, dict) and value:
        for k, v in value.items():
            _flatten(v, f"{name}.{k}" if name else str(k), out)
    else:
        out.append((name, value))


def _cell(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (list, tuple)):
        return ", ".join(_cell(v) for v in value) or "none"
    if value is None or value == {}:
        return "—"
    return str(value)


def figures_table(figures: dict) -> str:
    """``figures`` as lines "name  value", nested keys joined with dots, names padded to
    one column: e.g. ``rooms_by_type.bedroom  2``."""
    rows: list = []
    _flatten(figures, "", rows)
    width = max((len(name) for name, _ in rows), default=0)
    return "\n".join(f"{name:<{width}}  {_cell(value)}" for name, value in rows)
