"""The printed metrics table: one Markdown row per difficulty, then the overall row."""

from __future__ import annotations

from collections.abc import Callable

_Cell = Callable[[dict], str]


def _pct(key: str, digits: int = 1) -> _Cell:
    return lambda m: "-" if m.get(key) is None else f"{100.0 * m[key]:.{digits}f}%"


def _num(key: str, digits: int) -> _Cell:
    return lambda m: "-" if m.get(key) is None else f"{m[key]:.{digits}f}"


def _count(key: str) -> _Cell:
    return lambda m: "-" if m.get(key) is None else str(int(m[key]))


COLUMNS: tuple[tuple[str, _Cell], ...] = (
    ("scenes", _count("scenes")),
    ("planned", _count("planned")),
    ("succ", _pct("succ_rate")),
    ("coll rate", _pct("coll_rate")),
    ("coll prop", _pct("coll_prop", 3)),
    ("long [m]", _num("long_offset", 3)),
    ("lat [m]", _num("lat_offset", 3)),
    ("orie [deg]", _num("orie_offset_deg", 2)),
    ("cover", _pct("cover_rate")),
    ("gear shifts", _num("gear_shifts", 2)),
    ("time med [ms]", _num("time_ms_median", 1)),
    ("time p95 [ms]", _num("time_ms_p95", 1)),
)


def format_table(result: dict) -> str:
    """A Markdown table of an :func:`multipark.metrics.evaluate` result.

    Args:
        result: with ``overall`` and ``by_difficulty`` metric sets (``planner`` optional).

    Returns:
        The table, one line per row, headed by the planner's name when known.
    """
    groups = list(result.get("by_difficulty", {}).items()) + [("overall", result["overall"])]
    header = ["set"] + [name for name, _ in COLUMNS]
    body = [[name] + [cell(m) for _, cell in COLUMNS] for name, m in groups]
    widths = [max(len(row[i]) for row in [header] + body) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.ljust(w) if i == 0 else c.rjust(w)
                                 for i, (c, w) in enumerate(zip(cells, widths))) + " |"

    rule = "|" + "|".join("-" * (w + 1) + ":" if i else ":" + "-" * (w + 1) for i, w in enumerate(widths)) + "|"
    lines = [line(header), rule] + [line(r) for r in body]
    if result.get("planner"):
        lines.insert(0, f"planner: {result['planner']}\n")
    return "\n".join(lines)
