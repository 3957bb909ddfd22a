"""Loss weights and switches of the two training stages (paper Eq. 7 and 8)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

OUTCOME_MODALITIES = ("none", "winner", "non_winner", "all")


@dataclass
class LossConfig:
    """Criterion settings; the paper's loss ablations are switches here, not code."""

    # --- imitation (paper Eq. 7), on the winner query of each GT segment
    w_waypoint: float = 1.0  # λ_p: smooth-L1 on the winner's integrated waypoints (x, y [m], yaw [rad])
    w_curvature: float = 1.0  # λ_c: smooth-L1 on the winner's chunk (κ / κ_max and Δs / ds_max)
    w_score: float = 1.0  # CE on the per-gear query scores (GT class by anchor matching)
    w_validity: float = 1.0  # λ_v: BCE on validity (1 real winner, 0 all queries at the pad slot)
    smooth_l1_beta: float = 0.1  # transition point of the smooth-L1 losses
    stop_jitter_pos: float = 0.15  # σ of the pad-slot start noise in x and y [m] (training only; see targets.py)
    stop_jitter_yaw: float = 0.03  # σ of the pad-slot start noise in yaw [rad]
    # --- perception heatmaps (both stages)
    w_occ: float = 1.0  # OCC heatmap loss
    w_psd: float = 1.0  # PSD heatmap loss
    heatmap_loss: str = "bce"  # "bce" or "focal" (sigmoid focal loss)
    focal_alpha: float = 0.25  # focal loss: weight of positive pixels
    focal_gamma: float = 2.0  # focal loss: focusing exponent
    w_depth: float = 0.0  # camera mode with the depth lift (model.camera_depth_bins > 0): cross-entropy of its depth head against the rendered depths of the feature rays (batch "depth_labels", multipark/dataset/camera_depth.py; criterion.depth_loss); 0 = the lift learns from the other losses alone
    occ_kind_weight: float = 1.0  # weight of the OCC loss on the cells of the obstacles other than parked cars (walls, curbs, pillars, boxes; batch "occ_kinds", multipark/dataset/obstacle_kinds.py) against 1 for every other cell; 1 = all cells alike
    w_dice: float = 0.0  # > 0: each heatmap loss also gets this times a soft Dice loss (1 - soft Dice per sample, criterion.soft_dice_loss), which rewards the overlap IoU scores and sharp edges; 0 = the BCE / focal term alone
    # --- argmax finetuning (paper Eq. 8)
    imitation_weight: float = 1.0  # λ_i on the imitation terms in stage 2; 0 = ablation "w/o imitation"
    outcome_weight: float = 0.02  # λ_o on the outcome terms (their gradients run through every rollout segment)
    w_endpoint: float = 1.0  # target-centric endpoint loss; 0 = ablation "w/o endpoint"
    w_collision: float = 5.0  # EC-ESDF collision loss Σ d_i²
    endpoint_heading_weight: float = 4.0  # endpoint loss = x_t² + y_t² + this · 2(1 - cos ψ_t)
    endpoint_delta: float | None = 1.0  # Huber transition of the endpoint loss [m]; null = literal ‖p_t‖² (outcome.py)
    collision_per_pose: bool = True  # collision loss averaged over the driven waypoints; false = literal sum
    collision_margin: float = 0.0  # [m] the stage-2 collision loss's EC-ESDF is that of the body grown by this (a distance kept to obstacles; criterion.py); 0 = the body itself
    outcome_modalities: str = "all"  # rollouts under the outcome loss: none | winner | non_winner | all
    # ("none": stage 2 keeps only the imitation terms, i.e. more teacher forcing at the stage-2 learning rate)
    rollout_top_k: int = 15  # first-segment queries per gear that start a rollout in stage 2 (15 = all)
    esdf_mode: str = "grid"  # EC-ESDF evaluation: "grid" (bilinear on a precomputed map) or "analytic"
    esdf_resolution: float = 0.05  # EC-ESDF grid cell [m]

    def __post_init__(self) -> None:
        if self.outcome_modalities not in OUTCOME_MODALITIES:
            raise ValueError(f"loss.outcome_modalities must be one of {OUTCOME_MODALITIES}, "
                             f"got {self.outcome_modalities!r}")
        if self.heatmap_loss not in ("bce", "focal"):
            raise ValueError(f"loss.heatmap_loss must be 'bce' or 'focal', got {self.heatmap_loss!r}")
        if self.esdf_mode not in ("grid", "analytic"):
            raise ValueError(f"loss.esdf_mode must be 'grid' or 'analytic', got {self.esdf_mode!r}")
        if not self.w_depth >= 0.0:
            raise ValueError(f"loss.w_depth must be non-negative, got {self.w_depth}")
        if not self.occ_kind_weight > 0.0:
            raise ValueError(f"loss.occ_kind_weight must be positive, got {self.occ_kind_weight}")
        if not self.w_dice >= 0.0:
            raise ValueError(f"loss.w_dice must be non-negative, got {self.w_dice}")
        if not 0.0 <= self.collision_margin <= 1.0:
            raise ValueError(f"loss.collision_margin must be within [0, 1] m, got {self.collision_margin}")

    def to_dict(self) -> dict:
        d = asdict(self)
        if not self.collision_margin:
            d.pop("collision_margin")  # a config without the margin reads (and is fingerprinted) as before
        if not self.w_dice:
            d.pop("w_dice")  # as without the option
        if not self.w_depth:
            d.pop("w_depth")  # as without the option
        if self.occ_kind_weight == 1.0:
            d.pop("occ_kind_weight")  # as without the option
        return d

    @classmethod
    def from_dict(cls, d: dict) -> LossConfig:
        from multipark.io.config_check import build_known

        return build_known(cls, d, "loss")
