"""Validation from real rollouts: :meth:`MultiPark.generate` on held-out scenes.

Built-in metrics, on the best candidate (highest score) of each scene unless named ``min_``:

- ``val_loss``: the teacher-forcing (stage-1) loss;
- ``val_pos_err`` [m], ``val_heading_err_deg``: final pose vs target;
- ``val_min_pos_err`` [m]: the smallest final position error among the K candidates;
- ``val_coll_rate``: share of scenes whose path has an obstacle point inside the footprint
  (EC-ESDF < -1 cm) at a waypoint — a cheap proxy of the exact collision metric;
- ``val_reach_rate``: share within 0.5 m and 5° of the target and without that collision;
- ``val_num_segments``: mean segment count.

A caller-supplied ``hook(result) -> dict[str, float]`` adds its own metrics (e.g. the project's
metrics module on plan files). ``result`` holds numpy arrays over the N validated samples, in
the ego frame of each planning start: ``index`` ``(N,)`` dataset indices, ``target_pose``
``(N, 3)``, and per candidate (best first) ``final_pose`` ``(N, K, 3)``, ``gear`` ``(N, K, N_s)``,
``ds`` ``(N, K, N_s)``, ``kappa`` ``(N, K, N_s, N_p)``, ``waypoints`` ``(N, K, N_s, N_p + 1, 3)``,
``num_segments`` ``(N, K)``, ``score`` ``(N, K)``, ``collision`` ``(N, K)`` bool.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Subset

from multipark.model.anchors import AnchorSet
from multipark.model.criterion import MultiParkCriterion
from multipark.model.multipark_model import MultiPark
from multipark.model.pose_ops import angle_diff
from multipark.training.collate import collate, to_device
from multipark.training.step import compute_losses, image_inputs

ValHook = Callable[[dict[str, np.ndarray]], dict[str, float]]
COLLISION_DEPTH = 0.01  # EC-ESDF below minus this counts as a collision [m]
REACH_POS, REACH_HEADING_DEG = 0.5, 5.0


@torch.no_grad()
def rollout_dataset(model: MultiPark, criterion: MultiParkCriterion, anchors: AnchorSet, dataset: Dataset,
                    device: torch.device, batch_size: int = 32, top_k: int = 1,
                    max_samples: int = 0) -> tuple[dict[str, np.ndarray], float]:
    """Roll the model out on (the first ``max_samples`` of) ``dataset``.

    Returns:
        ``(result, val_loss)``: the ``result`` arrays of the module docstring and the mean
        teacher-forcing loss.
    """
    was_training = model.training
    model.eval()
    n = len(dataset) if max_samples <= 0 else min(max_samples, len(dataset))
    loader = DataLoader(Subset(dataset, range(n)), batch_size=batch_size, shuffle=False, collate_fn=collate)
    parts: dict[str, list[np.ndarray]] = {}
    loss_sum = 0.0
    for batch in loader:
        batch = to_device(batch, device)
        b = batch["bev"].shape[0]
        total, _ = compute_losses(model, criterion, anchors, batch, stage=1)
        loss_sum += float(total) * b
        out = model.generate(batch["bev"], batch["target_pose"], top_k=top_k, **image_inputs(batch))
        bb, k = out["gear"].shape[:2]
        d = criterion.esdf.at_poses(out["waypoints"].reshape(bb, k, -1, 3), batch["obstacle_points"],
                                    batch["obstacle_mask"])  # (B, K, P, M)
        mask = out["segment_mask"].unsqueeze(-1).expand(out["waypoints"].shape[:-1]).reshape(bb, k, -1)
        collision = ((d.amin(-1) < -COLLISION_DEPTH) & mask).any(-1)
        rec = {"target_pose": batch["target_pose"], "collision": collision}
        names = ("final_pose", "gear", "ds", "kappa", "waypoints", "num_segments", "score")
        rec.update({name: out[name] for name in names})
        for name, v in rec.items():
            parts.setdefault(name, []).append(v.cpu().numpy())
    if was_training:
        model.train()
    result = {name: np.concatenate(v) for name, v in parts.items()}
    result["index"] = np.arange(n)
    return result, loss_sum / max(n, 1)


def rollout_metrics(result: dict[str, np.ndarray]) -> dict[str, float]:
    """The built-in metrics (module docstring) of a rollout result."""
    fp, tp = torch.as_tensor(result["final_pose"]), torch.as_tensor(result["target_pose"])
    pos = torch.linalg.norm(fp[..., :2] - tp[:, None, :2], dim=-1)  # (N, K)
    head = angle_diff(fp[..., 2], tp[:, None, 2]).abs() * (180.0 / math.pi)
    coll = torch.as_tensor(result["collision"])
    reach = (pos[:, 0] < REACH_POS) & (head[:, 0] < REACH_HEADING_DEG) & ~coll[:, 0]
    return {"val_pos_err": float(pos[:, 0].mean()), "val_heading_err_deg": float(head[:, 0].mean()),
            "val_min_pos_err": float(pos.amin(-1).mean()), "val_coll_rate": float(coll[:, 0].float().mean()),
            "val_reach_rate": float(reach.float().mean()),
            "val_num_segments": float(np.mean(result["num_segments"][:, 0]))}


def validate(model: MultiPark, criterion: MultiParkCriterion, anchors: AnchorSet, dataset: Dataset,
             device: torch.device, batch_size: int = 32, top_k: int = 1, max_samples: int = 0,
             hook: ValHook | None = None) -> dict[str, float]:
    """Validation metrics: built-in ones plus ``hook``'s."""
    result, val_loss = rollout_dataset(model, criterion, anchors, dataset, device, batch_size, top_k, max_samples)
    metrics = {"val_loss": val_loss, **rollout_metrics(result)}
    if hook is not None:
        metrics.update({k: float(v) for k, v in hook(result).items()})
    return metrics
