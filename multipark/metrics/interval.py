"""Confidence intervals of rates measured on a finite number of scenes."""

from __future__ import annotations

import math

Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval (95 % by default) of a rate of ``k`` successes in ``n`` trials.

    Unlike the normal approximation it stays within [0, 1] and is sensible at rates near 0 or 1;
    ``(nan, nan)`` when ``n`` is 0.
    """
    if n == 0:
        return float("nan"), float("nan")
    if not 0 <= k <= n:
        raise ValueError(f"wilson: need 0 <= k <= n, got k={k}, n={n}")
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def rate_text(k: int, n: int, digits: int = 2) -> str:
    """``"0.85 [0.78, 0.90]"``: the rate and its 95 % Wilson interval (``"–"`` when ``n`` is 0)."""
    if n == 0:
        return "–"
    lo, hi = wilson(k, n)
    return f"{k / n:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"
