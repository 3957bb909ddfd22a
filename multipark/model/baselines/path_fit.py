"""Curvature-limited fit of gear-segment chunks to waypoints (the waypoint baselines' output).

A waypoint method emits positions (and, ParkingMLP, headings) but no curvature. Its path is
turned into the plan contract's gear segments by fitting, jointly over all segments, one
curvature chunk ``{Δs, κ_1 … κ_Np}`` (:mod:`multipark.data.chunks`, paper Eq. 3) per segment:

- the chain starts at the ego start ``(0, 0, 0)``; each chunk starts at the previous one's end
  pose and is driven in its gear, so joints are exact, gears alternate and every step moves
  along the heading (the RK2 integration of :func:`multipark.geometry.integrate_chunk`, each
  piece in :data:`SUBSTEPS` steps, so the fitted curve is the plan's dense path, which
  :func:`multipark.model.paths.rollout_paths` integrates in steps of at most 0.25 m, to
  millimetres, and not the coarser one-step-per-piece integration, which overshoots by
  ``(hκ)² / 24`` of each piece's length ``h``);
- every ``|κ_l|`` is bounded by ``kappa_max`` (the vehicle's ``1 / R_min``) as a hard bound of
  the least-squares problem (:func:`scipy.optimize.least_squares`, ``trf``), so the result is
  within the curvature limit by construction;
- the residuals are the distances from each segment's points to the chain at the points' arc
  fractions (their chord length along the segment over the segment's, which for points spaced
  as the GT paths are, at equal arc length, is the arc fraction to well under 1 %), the
  headings' differences (times :data:`YAW_SCALE`) where the method predicts headings, and two
  small regularisers (the change of κ from piece to piece, and κ itself) that decide what the
  points leave open (a segment with its end point only). The final point, its heading and the
  cusps weigh :data:`END_WEIGHT` / :data:`CUSP_WEIGHT` times more: the final pose is scored, a
  cusp is where the gear changes.

The headings of a path that predicts none are the fit's: the heading of the curvature-limited
curve through the points, final heading included. The regularisers are small: on the expert's
paths of 100 validation scenes, ten / a hundred times larger ones smoothed its curvature steps
and missed its final heading by 0.76° / 2.3° on average (99 / 96 successful), these by 0.35°
(100 successful). The Jacobian is analytic (a change of one step's curvature turns the rest
of the chain about the middle of that step; one of an earlier segment moves the later ones
rigidly with its end pose); one fit takes about 0.1 s of a loaded CPU core for 30 points.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from multipark.data.chunks import segment_to_chunk
from multipark.geometry.integrate import integrate_chunk
from multipark.geometry.se2 import wrap_angle

END_WEIGHT = 10.0  # weight of the final point (and its heading) relative to the other points
CUSP_WEIGHT = 3.0  # weight of a segment's last point where the gear changes
YAW_SCALE = 1.0  # [m/rad] heading residual scale where headings are given (1 deg ~ 1.7 cm)
SMOOTH = 0.002  # [m^2] weight of the piece-to-piece change of κ
SMALL = 0.0002  # [m^2] weight of κ itself
MIN_LENGTH = 1e-3  # [m] shortest fitted segment
SUBSTEPS = 4  # RK2 steps per piece in the fit (and in chunk_output): within millimetres of the exact arcs
FIT_OPTIONS = dict(x_scale="jac", max_nfev=200)  # scipy.optimize.least_squares options


class _Problem:
    """The fit's weighted residuals and their Jacobian (analytic) for one parameter vector.

    Parameters: per segment its length ``L`` and its ``N_p`` curvatures, ``(n (1 + N_p),)``.
    """

    def __init__(self, segments: list[np.ndarray], gears: list[int], yaws: list[np.ndarray] | None, n_pieces: int):
        self.gears, self.n_p, self.n = gears, n_pieces, len(segments)
        self.targets, self.piece, self.frac, self.weight, self.yaw = [], [], [], [], []
        for k, seg in enumerate(segments):
            chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(seg, axis=0), axis=1))])
            u = np.append(chord[1:] / chord[-1], 1.0)  # arc fraction of each point after the start, then the end
            j = np.minimum((u * n_pieces * SUBSTEPS).astype(int), n_pieces * SUBSTEPS - 1)  # its sub-step
            w = np.ones(len(u) - 1)
            w[-1] = END_WEIGHT if k == self.n - 1 else CUSP_WEIGHT
            self.targets.append(seg[1:])
            self.piece.append(j)
            self.frac.append(u * n_pieces * SUBSTEPS - j)
            self.weight.append(w)
            self.yaw.append(None if yaws is None else yaws[k])
        self._theta: np.ndarray | None = None

    def _params(self, theta: np.ndarray, k: int) -> tuple[float, np.ndarray]:
        p = theta[k * (1 + self.n_p):(k + 1) * (1 + self.n_p)]
        return float(p[0]), p[1:]

    def _evaluate(self, theta: np.ndarray) -> None:
        """Per segment: the poses ``(n_k + 1, 3)`` of its points and end, and their derivatives
        ``(n_k + 1, 3, 1 + N_p)`` with respect to the segment's own parameters.

        Each piece is integrated in :data:`SUBSTEPS` RK2 steps (as the plan's dense path is), the
        derivatives first with respect to each sub-step's curvature, then summed per piece.
        """
        if self._theta is not None and np.array_equal(theta, self._theta):
            return
        n_p, start = self.n_p * SUBSTEPS, np.zeros(3)
        self.poses, self.local = [], []
        for k, g in enumerate(self.gears):
            length, kap = self._params(theta, k)
            kap = np.repeat(kap, SUBSTEPS)
            h = g * length / n_p
            way = integrate_chunk(start, length / n_p, kap, g)  # (N_p SUBSTEPS + 1, 3)
            j, f = self.piece[k], self.frac[k]
            hf = f * h
            mf = way[j, 2] + 0.5 * hf * kap[j]
            pose = np.stack([way[j, 0] + hf * np.cos(mf), way[j, 1] + hf * np.sin(mf), way[j, 2] + hf * kap[j]], -1)
            d = np.zeros((len(j), 3, 1 + n_p))
            # curvature of an earlier piece q turns everything after it about the middle of its chord
            mid = 0.5 * (way[:-1, :2] + way[1:, :2])  # (N_p SUBSTEPS, 2)
            before = np.arange(n_p)[None] < j[:, None]  # (n, N_p SUBSTEPS)
            d[:, 0, 1:] = np.where(before, -h * (pose[:, 1:2] - mid[None, :, 1]), 0.0)
            d[:, 1, 1:] = np.where(before, h * (pose[:, 0:1] - mid[None, :, 0]), 0.0)
            d[:, 2, 1:] = np.where(before, h, 0.0)
            rows = np.arange(len(j))
            d[rows, 0, 1 + j] = -0.5 * hf ** 2 * np.sin(mf)
            d[rows, 1, 1 + j] = 0.5 * hf ** 2 * np.cos(mf)
            d[rows, 2, 1 + j] = hf
            # length: every step scales with h = g L / (N_p SUBSTEPS), every turn with h as well
            cum = np.concatenate([[0.0], np.cumsum(kap)])  # turn per unit h before each piece
            m = way[:-1, 2] + 0.5 * h * kap
            a = cum[:-1] + 0.5 * kap
            tx = np.concatenate([[0.0], np.cumsum(np.cos(m) - h * a * np.sin(m))])
            ty = np.concatenate([[0.0], np.cumsum(np.sin(m) + h * a * np.cos(m))])
            af = cum[j] + 0.5 * f * kap[j]
            d[:, 0, 0] = (tx[j] + f * np.cos(mf) - hf * af * np.sin(mf)) * g / n_p
            d[:, 1, 0] = (ty[j] + f * np.sin(mf) + hf * af * np.cos(mf)) * g / n_p
            d[:, 2, 0] = (cum[j] + f * kap[j]) * g / n_p
            self.poses.append(pose)
            self.local.append(np.concatenate([d[:, :, :1], d[:, :, 1:].reshape(len(j), 3, self.n_p, SUBSTEPS).sum(-1)],
                                             axis=2))
            start = way[-1]
        self._theta = theta.copy()

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """``(n_res,)`` weighted residuals (module docstring)."""
        self._evaluate(theta)
        res = []
        for k in range(self.n):
            pose, w = self.poses[k][:-1], self.weight[k]
            res.append(((pose[:, :2] - self.targets[k]) * w[:, None]).ravel())
            if self.yaw[k] is not None:
                res.append(YAW_SCALE * w * wrap_angle(pose[:, 2] - self.yaw[k]))
            _, kap = self._params(theta, k)
            res.append(np.sqrt(SMOOTH) * np.diff(kap))
            res.append(np.sqrt(SMALL) * kap)
        return np.concatenate(res)

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """``(n_res, n_vars)``: the derivatives of :meth:`residuals`.

        A change of an earlier segment moves its end pose, and everything after it rigidly with it.
        """
        self._evaluate(theta)
        n_p, width = self.n_p, 1 + self.n_p
        blocks = []
        for k in range(self.n):
            pose, w = self.poses[k][:-1], self.weight[k]
            d = np.zeros((len(pose), 3, self.n * width))
            d[:, :, k * width:(k + 1) * width] = self.local[k][:-1]
            for e in range(k):
                end, d_end = self.poses[e][-1], self.local[e][-1]  # (3,), (3, 1 + N_p)
                rigid = np.zeros((len(pose), 3, 3))
                rigid[:, 0, 0] = rigid[:, 1, 1] = rigid[:, 2, 2] = 1.0
                rigid[:, 0, 2] = -(pose[:, 1] - end[1])
                rigid[:, 1, 2] = pose[:, 0] - end[0]
                d[:, :, e * width:(e + 1) * width] = rigid @ d_end
            blocks.append((d[:, :2] * w[:, None, None]).reshape(-1, self.n * width))
            if self.yaw[k] is not None:
                blocks.append(YAW_SCALE * w[:, None] * d[:, 2])
            reg = np.zeros((2 * n_p - 1, self.n * width))
            cols = k * width + 1 + np.arange(n_p)
            reg[np.arange(n_p - 1), cols[:-1]] = -np.sqrt(SMOOTH)
            reg[np.arange(n_p - 1), cols[1:]] = np.sqrt(SMOOTH)
            reg[n_p - 1 + np.arange(n_p), cols] = np.sqrt(SMALL)
            blocks.append(reg)
        return np.concatenate(blocks)


def _initial(segments: list[np.ndarray], gears: list[int], n_pieces: int, kappa_max: float) -> np.ndarray:
    """Lengths from the chords; curvatures from the turn of the motion direction (gear-signed,
    the mean of neighbouring chords' directions at each point), clipped to the bound."""
    theta = []
    for seg, g in zip(segments, gears):
        d = np.diff(seg, axis=0)
        edge = np.arctan2(d[:, 1], d[:, 0])
        inner = np.arctan2(np.sin(edge[:-1]) + np.sin(edge[1:]), np.cos(edge[:-1]) + np.cos(edge[1:]))
        heading = np.unwrap(np.concatenate([edge[:1], inner, edge[-1:]]))
        _, kappa, way = segment_to_chunk(np.concatenate([seg, heading[:, None]], axis=1), g, n_pieces)
        length = max(float(np.linalg.norm(np.diff(way[:, :2], axis=0), axis=1).sum()), MIN_LENGTH)
        theta.append(np.concatenate([[length], np.clip(kappa, -kappa_max, kappa_max)]))
    return np.concatenate(theta)


def fit_chunks(segments: list[np.ndarray], gears: list[int], n_pieces: int, kappa_max: float,
               yaws: list[np.ndarray] | None = None) -> list[tuple[float, np.ndarray]]:
    """Fit one curvature-limited chunk per gear segment (module docstring).

    Args:
        segments: per segment ``(n_k + 1, 2)`` ego-frame positions, its start (the previous
            segment's last point; ``(0, 0)`` for the first) first, ``n_k >= 1``, each point apart
            from the previous one.
        gears: per segment +1 or -1, alternating.
        n_pieces: ``N_p``.
        kappa_max: ``|κ|`` bound [1/m].
        yaws: per segment ``(n_k,)`` headings [rad] of its points after the start, or ``None``.

    Returns:
        Per segment ``(ds, kappa)``: piece length [m] and ``(N_p,)`` curvatures, ``|κ| <= kappa_max``.
    """
    if not segments:
        return []
    problem = _Problem(segments, gears, yaws, n_pieces)
    x0 = _initial(segments, gears, n_pieces, kappa_max)
    lower = np.tile(np.concatenate([[MIN_LENGTH], np.full(n_pieces, -kappa_max)]), len(segments))
    upper = np.tile(np.concatenate([[np.inf], np.full(n_pieces, kappa_max)]), len(segments))

    theta = least_squares(problem.residuals, np.clip(x0, lower, upper), jac=problem.jacobian, bounds=(lower, upper),
                          method="trf", **FIT_OPTIONS).x
    out = []
    for k in range(len(segments)):
        p = theta[k * (1 + n_pieces):(k + 1) * (1 + n_pieces)]
        out.append((float(p[0]) / n_pieces, np.clip(p[1:], -kappa_max, kappa_max)))
    return out
