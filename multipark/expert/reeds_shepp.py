"""Reeds–Shepp shortest paths (Reeds & Shepp 1990), vectorised over batches of pose pairs.

The formulas are those of the paper's §8 as corrected in OMPL's ``ReedsSheppStateSpace``:
eight base formulas (CSC: 8.1, 8.2; CCC: 8.3/8.4; CCCC: 8.7, 8.8; CCSC: 8.9, 8.10;
CCSCC: 8.11), each applied to the eight *timeflip* × *reflect* × *backwards* symmetric
variants of the goal. The 64 candidate words so obtained hold the paper's 48 (some appear
twice, which does no harm). Lengths and costs are computed for a whole batch of goals with a
fixed number of numpy operations, which is what the Hybrid A* heuristic needs.

A word is a list of pieces ``(signed length [m], curvature [1/m])``: positive lengths drive
forward, negative ones backward; the curvature is ``+1/R`` (left turn when driving forward),
``-1/R`` or ``0``. Driving a piece from pose ``p`` ends at
``exact_arc(p, length, curvature)``.
"""

from __future__ import annotations

import numpy as np

from multipark.expert.pieces import Piece, merge_pieces, sample_pieces
from multipark.geometry.se2 import relative

_PI = np.pi
_HALF_PI = 0.5 * np.pi
_ZERO = 1e-10  # OMPL's ZERO (10 eps) loosened a little for the vectorised round-off
_MIN_PIECE = 1e-9  # pieces shorter than this (in radius units) are dropped


def _mod2pi(x: np.ndarray) -> np.ndarray:
    """Wrap to ``[-pi, pi)`` (OMPL's ``mod2pi`` up to the end point)."""
    return np.remainder(x + _PI, 2.0 * _PI) - _PI


def _tau_omega(u, v, xi, eta, phi):
    delta = _mod2pi(u - v)
    a = np.sin(u) - np.sin(delta)
    b = np.cos(u) - np.cos(delta) - 1.0
    t1 = np.arctan2(eta * a - xi * b, xi * a + eta * b)
    t2 = 2.0 * (np.cos(delta) - np.cos(v) - np.cos(u)) + 3.0
    tau = np.where(t2 < 0, _mod2pi(t1 + _PI), _mod2pi(t1))
    omega = _mod2pi(tau - u + v - phi)
    return tau, omega


# --- base formulas -------------------------------------------------------------------------
# Each takes the goal ``g`` (a :class:`_Goal`, radius units) and returns (pieces, valid).


class _Goal:
    """Goal coordinates and the two circle-centre offsets every formula starts from.

    ``A = (x - sin φ, y - 1 + cos φ)`` (formulas 8.1, 8.3, 8.9) and
    ``B = (x + sin φ, y - 1 - cos φ)`` (8.2, 8.7, 8.8, 8.10, 8.11), each with its norm and angle.
    """

    __slots__ = ("phi", "xa", "ya", "ra", "ta", "xb", "yb", "rb", "tb")

    def __init__(self, x: np.ndarray, y: np.ndarray, phi: np.ndarray, sp: np.ndarray, cp: np.ndarray):
        self.phi = phi
        self.xa, self.ya = x - sp, y - 1.0 + cp
        self.xb, self.yb = x + sp, y - 1.0 - cp
        self.ra, self.ta = np.hypot(self.xa, self.ya), np.arctan2(self.ya, self.xa)
        self.rb, self.tb = np.hypot(self.xb, self.yb), np.arctan2(self.yb, self.xb)


def _lp_sp_lp(g: _Goal):  # 8.1: L+ S+ L+
    t, u = g.ta, g.ra
    v = _mod2pi(g.phi - t)
    return (t, u, v), (t >= -_ZERO) & (v >= -_ZERO)


def _lp_sp_rp(g: _Goal):  # 8.2: L+ S+ R+
    u1 = g.rb * g.rb
    u = np.sqrt(np.maximum(u1 - 4.0, 0.0))
    t = _mod2pi(g.tb + np.arctan2(2.0, u))
    v = _mod2pi(t - g.phi)
    return (t, u, v), (u1 >= 4.0) & (t >= -_ZERO) & (v >= -_ZERO)


def _lp_rm_l(g: _Goal):  # 8.3 / 8.4: L+ R- L
    u = -2.0 * np.arcsin(np.minimum(0.25 * g.ra, 1.0))
    t = _mod2pi(g.ta + 0.5 * u + _PI)
    v = _mod2pi(g.phi - t + u)
    return (t, u, v), (g.ra <= 4.0) & (t >= -_ZERO) & (u <= _ZERO)


def _lp_rup_lum_rm(g: _Goal):  # 8.7: L+ R+ L- R-
    rho = 0.25 * (2.0 + g.rb)
    u = np.arccos(np.minimum(rho, 1.0))
    t, v = _tau_omega(u, -u, g.xb, g.yb, g.phi)
    return (t, u, -u, v), (rho <= 1.0) & (t >= -_ZERO) & (v <= _ZERO)


def _lp_rum_lum_rp(g: _Goal):  # 8.8: L+ R- L- R+
    rho = (20.0 - g.rb * g.rb) / 16.0
    u = -np.arccos(np.clip(rho, -1.0, 1.0))
    t, v = _tau_omega(u, u, g.xb, g.yb, g.phi)
    ok = (rho >= 0.0) & (rho <= 1.0) & (u >= -_HALF_PI)
    return (t, u, u, v), ok & (t >= -_ZERO) & (v >= -_ZERO)


def _lp_rm_sm_lm(g: _Goal):  # 8.9: L+ R-(pi/2) S- L-
    r = np.sqrt(np.maximum(g.ra * g.ra - 4.0, 0.0))
    u = 2.0 - r
    t = _mod2pi(g.ta + np.arctan2(r, -2.0))
    v = _mod2pi(g.phi - _HALF_PI - t)
    return (t, _HALF_PI_NEG, u, v), (g.ra >= 2.0) & (t >= -_ZERO) & (u <= _ZERO) & (v <= _ZERO)


def _lp_rm_sm_rm(g: _Goal):  # 8.10: L+ R-(pi/2) S- R-
    t = np.arctan2(g.xb, -g.yb)
    u = 2.0 - g.rb
    v = _mod2pi(t + _HALF_PI - g.phi)
    return (t, _HALF_PI_NEG, u, v), (g.rb >= 2.0) & (t >= -_ZERO) & (u <= _ZERO) & (v <= _ZERO)


def _lp_rm_slm_rp(g: _Goal):  # 8.11: L+ R-(pi/2) S- L-(pi/2) R+
    u = 4.0 - np.sqrt(np.maximum(g.rb * g.rb - 4.0, 0.0))
    t = _mod2pi(np.arctan2((4.0 - u) * g.xb - 2.0 * g.yb, -2.0 * g.xb + (u - 4.0) * g.yb))
    v = _mod2pi(t - g.phi)
    return (t, _HALF_PI_NEG, u, _HALF_PI_NEG, v), (g.rb >= 2.0) & (u <= _ZERO) & (t >= -_ZERO) & (v >= -_ZERO)


_HALF_PI_NEG = -_HALF_PI  # the fixed quarter turn of the CCSC and CCSCC families (a scalar, broadcast)


_FAMILIES = (
    (_lp_sp_lp, "LSL"),
    (_lp_sp_rp, "LSR"),
    (_lp_rm_l, "LRL"),
    (_lp_rup_lum_rm, "LRLR"),
    (_lp_rum_lum_rp, "LRLR"),
    (_lp_rm_sm_lm, "LRSL"),
    (_lp_rm_sm_rm, "LRSR"),
    (_lp_rm_slm_rp, "LRSLR"),
)
_NP = 5  # most pieces in a word
_NV = 8  # symmetric variants: identity, timeflip, reflect, both; then the same backwards
_FLIP = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])  # timeflip negates the lengths
_SWAP = str.maketrans("LR", "RL")


def _letters() -> tuple[str, ...]:
    """Letters of the ``len(_FAMILIES) * _NV`` words (padded with ``S`` to :data:`_NP`)."""
    out = []
    for _, base in _FAMILIES:
        base = base.ljust(_NP, "S")
        for k in range(_NV):
            w = base.translate(_SWAP) if k % 4 >= 2 else base
            out.append(w[::-1] if k >= 4 else w)
    return tuple(out)


WORD_LETTERS = _letters()
"""Letters of every candidate word (64: 8 formulas × 8 symmetric variants; some coincide)."""
_CURVED = np.array([[c != "S" for c in w] for w in WORD_LETTERS])  # (W, _NP)
_SIGN = np.array([[{"L": 1.0, "R": -1.0, "S": 0.0}[c] for c in w] for w in WORD_LETTERS])  # (W, _NP)


def _solve(x: np.ndarray, y: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every candidate word for goals ``(x, y, phi)`` in the start frame, radius units.

    Args:
        x, y, phi: ``(N,)``.

    Returns:
        ``pieces`` ``(W, _NP, N)`` signed piece lengths (radius units; turning angle for arcs)
        in driving order, and ``valid`` ``(W, N)`` bool.
    """
    n = len(x)
    c, s = np.cos(phi), np.sin(phi)
    xb, yb = x * c + y * s, x * s - y * c
    vx = np.concatenate([x, -x, x, -x, xb, -xb, xb, -xb])
    vy = np.concatenate([y, y, -y, -y, yb, yb, -yb, -yb])
    vp = np.concatenate([phi, -phi, -phi, phi] * 2)
    sp = np.concatenate([s, -s, -s, s] * 2)
    cp = np.concatenate([c] * _NV)
    goal = _Goal(vx, vy, vp, sp, cp)
    pieces = np.zeros((len(_FAMILIES), _NP, _NV * n))
    valid = np.empty((len(_FAMILIES), _NV * n), dtype=bool)
    for f, (formula, _) in enumerate(_FAMILIES):
        p, ok = formula(goal)
        for r, arr in enumerate(p):
            pieces[f, r] = arr
        valid[f] = ok
    pieces = pieces.reshape(len(_FAMILIES), _NP, _NV, n) * _FLIP[None, None, :, None]
    pieces[:, :, 4:] = pieces[:, ::-1, 4:]
    pieces = pieces.transpose(0, 2, 1, 3).reshape(len(_FAMILIES) * _NV, _NP, n)
    return pieces, valid.reshape(len(_FAMILIES) * _NV, n)


def _local(start, goal, radius: float):
    rel = relative(np.asarray(start, dtype=float), np.asarray(goal, dtype=float)).reshape(-1, 3)
    return rel[:, 0] / radius, rel[:, 1] / radius, rel[:, 2]


def _single(start, goal) -> bool:
    return np.ndim(start) == 1 and np.ndim(goal) == 1


def rs_length(start, goal, radius: float) -> np.ndarray | float:
    """Length of the shortest Reeds–Shepp path.

    Args:
        start, goal: ``(3,)`` or ``(N, 3)`` poses (broadcast against each other).
        radius: turning radius [m].

    Returns:
        A float for single poses, else ``(N,)`` lengths [m].
    """
    pieces, valid = _solve(*_local(start, goal, radius))
    best = np.where(valid, np.abs(pieces).sum(axis=1), np.inf).min(axis=0) * radius
    return float(best[0]) if _single(start, goal) else best


def rs_cost(start, goal, radius: float, reverse_weight: float = 1.0, gear_switch: float = 0.0,
            steer: float = 0.0) -> np.ndarray | float:
    """Cheapest Reeds–Shepp word under a path cost, ignoring obstacles.

    The cost of a word is ``Σ |Δs| (w_gear + steer·[arc]) + gear_switch·cusps`` with
    ``w_gear`` 1 forward and ``reverse_weight`` backward (``steer`` is the cost per metre of
    an arc at the radius, i.e. at full steering of the search).

    Args:
        start, goal: ``(3,)`` or ``(N, 3)`` poses (broadcast).
        radius: turning radius [m].

    Returns:
        A float for single poses, else ``(N,)``.
    """
    pieces, valid = _solve(*_local(start, goal, radius))
    curved = _CURVED[:, :, None]
    fwd = np.maximum(pieces, 0.0)
    rev = np.maximum(-pieces, 0.0)
    total = radius * (fwd * (1.0 + steer * curved) + rev * (reverse_weight + steer * curved)).sum(axis=1)
    if gear_switch:
        sign = np.sign(np.where(np.abs(pieces) > _MIN_PIECE, pieces, 0.0))
        total = total + gear_switch * ((sign[:, 1:] * sign[:, :-1]) < 0).sum(axis=1)
    best = np.where(valid, total, np.inf).min(axis=0)
    return float(best[0]) if _single(start, goal) else best


def rs_words(start, goal, radius: float) -> list[list[Piece]]:
    """Every feasible Reeds–Shepp word from ``start`` to ``goal``, shortest first.

    Args:
        start, goal: ``(3,)`` poses.
        radius: turning radius [m].

    Returns:
        Words as lists of pieces ``(signed length [m], curvature [1/m])`` (zero-length
        pieces dropped); duplicates (same pieces) appear once.
    """
    pieces, valid = _solve(*_local(start, goal, radius))
    pieces, valid = pieces[:, :, 0], valid[:, 0]
    lengths = np.where(valid, np.abs(pieces).sum(axis=1), np.inf)
    out: list[list[Piece]] = []
    seen: set[tuple] = set()
    for w in np.argsort(lengths, kind="stable"):
        if not np.isfinite(lengths[w]):
            break
        word = merge_pieces([(float(a * radius), float(k / radius))
                             for a, k in zip(pieces[w], _SIGN[w]) if abs(a) >= _MIN_PIECE])
        key = tuple((round(l, 9), round(k, 9)) for l, k in word)
        if key not in seen:
            seen.add(key)
            out.append(word)
    return out


def rs_pieces(start, goal, radius: float) -> list[Piece]:
    """The shortest Reeds–Shepp word as pieces ``(signed length [m], curvature [1/m])``."""
    words = rs_words(start, goal, radius)
    if not words:  # cannot happen for finite input: CSC always has a solution
        raise ValueError("no Reeds–Shepp path found")
    return words[0]


def rs_path(start, goal, radius: float, step: float) -> list[tuple[int, np.ndarray]]:
    """The shortest Reeds–Shepp path, sampled.

    Args:
        start, goal: ``(3,)`` poses.
        radius: turning radius [m].
        step: largest spacing between consecutive poses [m].

    Returns:
        ``[(gear, (N, 3) poses), ...]`` gear segments; gear shifts fall exactly on sample
        points, the first pose is ``start`` and the last one ``goal`` (its yaw unwrapped to
        continue the path's yaw). Empty when ``start == goal``.
    """
    segs = sample_pieces(start, rs_pieces(start, goal, radius), step)
    if segs:
        last = segs[-1][1]
        g = np.asarray(goal, dtype=float)
        last[-1, :2] = g[:2]
        last[-1, 2] = last[-1, 2] + np.angle(np.exp(1j * (g[2] - last[-1, 2])))
    return segs
