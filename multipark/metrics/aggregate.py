"""Aggregation of per-scene metric rows into a metric set ``M`` (DESIGN.md §3).

Offsets, cover rate, gear shifts, path length and planning time are over the scenes with a
plan; every rate is over all scenes (a scene without a plan has no collision, is not valid
and is no success). An empty subset gives ``None``, never NaN, so the result is valid JSON.
"""

from __future__ import annotations

import numpy as np


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _rate(count: int, total: int) -> float | None:
    return count / total if total else None


def _percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def aggregate(rows: list[dict]) -> dict:
    """One metric set over per-scene rows of :func:`multipark.metrics.score_plan`.

    Args:
        rows: per-scene metric dicts.

    Returns:
        ``scenes``, ``planned`` (counts); ``long_offset``, ``lat_offset`` [m],
        ``orie_offset_deg``, ``cover_rate``, ``gear_shifts``, ``path_length`` [m] (means over
        planned scenes); ``coll_rate``, ``succ_rate``, ``valid_rate``, ``no_plan_rate``
        (fractions of all scenes); ``coll_prop`` (colliding poses / all poses, pooled);
        ``time_ms_median``, ``time_ms_p95`` (over planned scenes).
    """
    n = len(rows)
    planned = [r for r in rows if r["planned"]]
    poses = sum(int(r["poses"]) for r in rows)
    colliding = sum(int(r["colliding_poses"]) for r in rows)
    times = [float(r["time_ms"]) for r in planned if r.get("time_ms") is not None]

    def over_planned(key: str) -> float | None:
        return _mean([float(r[key]) for r in planned if r.get(key) is not None])

    return {
        "scenes": n,
        "planned": len(planned),
        "long_offset": over_planned("long_offset"),
        "lat_offset": over_planned("lat_offset"),
        "orie_offset_deg": over_planned("orie_offset_deg"),
        "cover_rate": over_planned("cover_rate"),
        "coll_rate": _rate(sum(bool(r["collision"]) for r in rows), n),
        "coll_prop": _rate(colliding, poses),
        "succ_rate": _rate(sum(bool(r["success"]) for r in rows), n),
        "valid_rate": _rate(sum(bool(r["valid"]) for r in rows), n),
        "no_plan_rate": _rate(n - len(planned), n),
        "gear_shifts": over_planned("gear_shifts"),
        "path_length": over_planned("path_length"),
        "time_ms_median": _percentile(times, 50.0),
        "time_ms_p95": _percentile(times, 95.0),
    }
