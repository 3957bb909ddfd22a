"""How well a camera-mode network perceives: its OCC and PSD heads against the true rasters.

A camera-mode checkpoint predicts the occupancy (OCC) and slot-marking (PSD) rasters of the BEV
grid from the images alone (docs/camera_mode.md). This module scores those predictions:

- :func:`predicted_heads` / :func:`predicted_heads_batch`: the heads' probabilities
  (``sigmoid`` of the logits) for observations, through the planner's own inputs
  (:meth:`~multipark.planner.camera_planner.CameraPlanner.inputs`) and ``model.encode``;
- :func:`true_rasters`: the exact OCC and PSD rasters at the scene's start, drawn as the data
  engine draws the training labels (:func:`multipark.data.features.build_features`, i.e.
  :func:`multipark.bev.raster.render_bev`). They are for scoring only: nothing that plans reads them;
- :func:`pool_iou`: the IoU arithmetic on ready rasters (thresholded predictions, a ``±radius``
  box around the ego, pooled over scenes and per difficulty);
- :func:`perception_rasters`: the predictions and truths of a list of scenes rendered by a
  :class:`~multipark.planner.camera_sensor.CameraSensor`, several observations per network call;
- :func:`perception_iou`: both of the above in one call.

IoU of a head on a set of scenes = sum over the scenes of ``|pred ∧ true|`` / sum of
``|pred ∨ true|``, counted on the cells whose centre lies within ``|x| ≤ radius`` and
``|y| ≤ radius`` (ego frame of the start pose); a prediction counts as set where its probability
is ``≥ threshold``. The mean per-scene IoU is given beside it (scenes whose union is empty, where
IoU is undefined, are left out of that mean).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import torch
from tqdm import tqdm

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.bev.raster import BEVExtentWarning, render_bev
from multipark.scenes.model import DIFFICULTIES, Scene

HEADS = ("occ", "psd")
DEFAULT_RADIUS = 10.0  # [m] half side of the scored box around the ego
DEFAULT_THRESHOLD = 0.5  # probability from which a predicted cell counts as set, unless told otherwise
# (the camera planner reads its heads at its own: multipark.planner.camera_planner.CAMERA_OCC_THRESHOLD)


# ---------------------------------------------------------------------------- network and truth
@torch.no_grad()
def predicted_heads_batch(planner, observations: Sequence) -> list[dict[str, np.ndarray]]:
    """The network's OCC and PSD probabilities for several observations, in one network call.

    Args:
        planner: a :class:`~multipark.planner.camera_planner.CameraPlanner`.
        observations: :class:`~multipark.planner.observation.CameraObservation` objects (at least one).

    Returns:
        Per observation ``{"occ": (H, W), "psd": (H, W)}`` float32 probabilities in ``[0, 1]`` on
        the planner's BEV grid (ego frame of the observation's start; row = x descending, column =
        y descending).
    """
    if not observations:
        raise ValueError("predicted_heads_batch: no observations")
    inputs = [planner.inputs(o) for o in observations]
    bev = torch.cat([f["bev"] for f in inputs])
    target = torch.cat([f["target_pose"] for f in inputs])
    images = torch.cat([f["images"] for f in inputs])
    scene = planner.model.encode(bev, target, images)
    occ = torch.sigmoid(scene["occ_logits"].float()).cpu().numpy()
    psd = torch.sigmoid(scene["psd_logits"].float()).cpu().numpy()
    return [{"occ": occ[b], "psd": psd[b]} for b in range(len(observations))]


def predicted_heads(planner, observation) -> dict[str, np.ndarray]:
    """The network's OCC and PSD probabilities ``{"occ": (H, W), "psd": (H, W)}`` float32 for one
    observation (see :func:`predicted_heads_batch`)."""
    return predicted_heads_batch(planner, [observation])[0]


def true_rasters(scene: Scene, bev_config: BEVConfig) -> dict[str, np.ndarray]:
    """The exact OCC and PSD rasters of ``scene`` at its start, as the data engine draws them
    (the labels ``occ_gt``, ``psd_gt`` of a training sample planned from the start).

    For scoring only: camera-mode planning never reads them. A target slot reaching outside the
    extent is not warned about here (the rasters are what they are).

    Returns:
        ``{"occ": (H, W), "psd": (H, W)}`` float32 0/1 on the grid of ``bev_config`` (ego frame of
        ``scene.start``).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BEVExtentWarning)
        r = render_bev(scene, pose=np.asarray(scene.start, dtype=float), config=bev_config, with_esdf=False)
    return {"occ": r["occ"], "psd": r["psd"]}


# ---------------------------------------------------------------------------- IoU arithmetic
def radius_mask(bev_config: BEVConfig, radius: float = DEFAULT_RADIUS) -> np.ndarray:
    """``(H, W)`` bool: the cells of the grid whose centre lies within ``|x| ≤ radius`` and
    ``|y| ≤ radius`` of the ego (its frame)."""
    if not radius > 0:
        raise ValueError(f"radius must be positive, got {radius}")
    xy = Grid.ego(bev_config, (0.0, 0.0, 0.0)).local_centres()
    eps = 1e-9
    return (np.abs(xy[..., 0]) <= radius + eps) & (np.abs(xy[..., 1]) <= radius + eps)


def _counts(pred: np.ndarray, true: np.ndarray, mask: np.ndarray, threshold: float, what: str) -> tuple[int, int]:
    """``(|pred ≥ t ∧ true|, |pred ≥ t ∨ true|)`` within ``mask``; all three ``(H, W)``."""
    pred, true = np.asarray(pred), np.asarray(true)
    if pred.shape != mask.shape or true.shape != mask.shape:
        raise ValueError(f"{what}: predicted {pred.shape} and true {true.shape} rasters must both be {mask.shape}")
    p = (pred >= threshold) & mask
    t = (true >= 0.5) & mask
    return int(np.count_nonzero(p & t)), int(np.count_nonzero(p | t))


def _ratio(inter: int, union: int) -> float | None:
    return inter / union if union > 0 else None


def _summary(rows: list[dict]) -> dict:
    out: dict = {"scenes": len(rows)}
    for h in HEADS:
        inter = sum(r[f"{h}_intersection"] for r in rows)
        union = sum(r[f"{h}_union"] for r in rows)
        per = [r[f"{h}_iou"] for r in rows if r[f"{h}_iou"] is not None]
        out.update({f"{h}_iou": _ratio(inter, union), f"{h}_iou_mean": float(np.mean(per)) if per else None,
                    f"{h}_intersection": inter, f"{h}_union": union})
    return out


def pool_iou(predictions: Sequence[dict[str, np.ndarray]], truths: Sequence[dict[str, np.ndarray]],
             bev_config: BEVConfig, *, scene_ids: Sequence[str] | None = None,
             difficulties: Sequence[str] | None = None, radius: float = DEFAULT_RADIUS,
             threshold: float = DEFAULT_THRESHOLD) -> dict:
    """OCC and PSD IoU of predicted against true rasters within ``±radius`` of the ego, pooled.

    Args:
        predictions: per scene ``{"occ": (H, W), "psd": (H, W)}`` probabilities (or 0/1).
        truths: per scene ``{"occ": (H, W), "psd": (H, W)}`` 0/1 rasters (a cell counts as set at ≥ 0.5).
        bev_config: the grid both are drawn on (for the ``±radius`` box).
        scene_ids: per scene, its id (default: its index).
        difficulties: per scene, its difficulty (default: all ``"all"``; no per-difficulty groups).
        radius: half side of the scored box [m].
        threshold: probability from which a predicted cell counts as set.

    Returns:
        JSON-ready: ``{"radius_m", "threshold", "overall": S, "by_difficulty": {difficulty: S},
        "scenes": [rows]}`` where ``S`` holds ``scenes``, ``occ_iou`` / ``psd_iou`` (pooled: sum of
        intersections over sum of unions; ``None`` where every union is empty), ``occ_iou_mean`` /
        ``psd_iou_mean`` (mean per-scene IoU over the scenes with a non-empty union) and the
        pooled ``*_intersection`` / ``*_union`` cell counts; a row holds ``scene_id``,
        ``difficulty`` and the scene's IoUs and counts.

    Raises:
        ValueError: lists of different lengths, a missing head, or rasters of another shape.
    """
    n = len(predictions)
    if len(truths) != n:
        raise ValueError(f"pool_iou: {n} predictions for {len(truths)} true rasters")
    ids = list(scene_ids) if scene_ids is not None else [str(i) for i in range(n)]
    levels = list(difficulties) if difficulties is not None else ["all"] * n
    if len(ids) != n or len(levels) != n:
        raise ValueError(f"pool_iou: {n} scenes but {len(ids)} scene ids and {len(levels)} difficulties")
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"threshold must be in (0, 1], got {threshold}")
    mask = radius_mask(bev_config, radius)
    rows = []
    for sid, level, pred, true in zip(ids, levels, predictions, truths):
        row: dict = {"scene_id": sid, "difficulty": level}
        for h in HEADS:
            if h not in pred or h not in true:
                raise ValueError(f"scene {sid}: no {h!r} raster in the {'prediction' if h not in pred else 'truth'}")
            inter, union = _counts(pred[h], true[h], mask, threshold, f"scene {sid}, {h}")
            row.update({f"{h}_iou": _ratio(inter, union), f"{h}_intersection": inter, f"{h}_union": union})
        rows.append(row)
    order = [d for d in DIFFICULTIES if d in levels] + sorted(set(levels) - set(DIFFICULTIES))
    by_level = {d: _summary([r for r in rows if r["difficulty"] == d]) for d in order} if difficulties is not None else {}
    return {"radius_m": float(radius), "threshold": float(threshold), "overall": _summary(rows),
            "by_difficulty": by_level, "scenes": rows}


# ---------------------------------------------------------------------------- end to end
def perception_rasters(planner, sensor, scenes: Sequence[Scene], progress: bool = True,
                       batch_size: int = 8) -> tuple[list[dict[str, np.ndarray]], list[dict[str, np.ndarray]]]:
    """The predicted heads and the true rasters of ``scenes``, ready for :func:`pool_iou`.

    Each scene is rendered by ``sensor`` at its start (its look drawn from the sensor's seed and
    the scene id), ``batch_size`` observations go through the network at once, and the truth is
    :func:`true_rasters` on the planner's grid.

    Returns:
        ``(predictions, truths)``: per scene ``{"occ": (H, W), "psd": (H, W)}`` probabilities and
        0/1 rasters.
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be at least 1, got {batch_size}")
    preds: list[dict[str, np.ndarray]] = []
    truths: list[dict[str, np.ndarray]] = []
    bar = tqdm(total=len(scenes), desc="perception", unit="scene", disable=not progress, dynamic_ncols=True)
    try:
        for k in range(0, len(scenes), batch_size):
            chunk = list(scenes[k:k + batch_size])
            preds += predicted_heads_batch(planner, [sensor.observe(s) for s in chunk])
            truths += [true_rasters(s, planner.bev) for s in chunk]
            bar.update(len(chunk))
    finally:
        bar.close()
    return preds, truths


def perception_iou(planner, sensor, scenes: Sequence[Scene], radius: float = DEFAULT_RADIUS,
                   threshold: float = DEFAULT_THRESHOLD, progress: bool = True, batch_size: int = 8) -> dict:
    """OCC and PSD IoU of a camera planner's heads on ``scenes`` (see :func:`pool_iou` for the result).

    Args:
        planner: a :class:`~multipark.planner.camera_planner.CameraPlanner`.
        sensor: a :class:`~multipark.planner.camera_sensor.CameraSensor` with the planner's rig.
        scenes: the scenes (any difficulty; ``"real"`` scenes form their own group).
        radius, threshold: as :func:`pool_iou`.
        progress: show a progress bar.
        batch_size: observations per network call.
    """
    preds, truths = perception_rasters(planner, sensor, scenes, progress=progress, batch_size=batch_size)
    return pool_iou(preds, truths, planner.bev, scene_ids=[s.id for s in scenes],
                    difficulties=[s.difficulty for s in scenes], radius=radius, threshold=threshold)
