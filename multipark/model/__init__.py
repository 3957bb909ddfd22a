"""The MultiPark network (DESIGN.md §4): BEV encoder, semi-anchor queries, segment decoder, criterion.

- :class:`ModelConfig`, :class:`LossConfig` — hyper-parameters and loss switches.
- :class:`MultiPark` — ``forward`` (teacher forcing, + differentiable rollout), ``rollout``,
  ``generate`` (inference, candidates best first).
- :class:`MultiParkCriterion` — both stages' losses with a ``weight_dict``.
- :func:`build_targets` — per-segment supervision (anchor matching, validity) from a batch.
- :class:`EgoESDF` — the ego-centric ESDF of the footprint for the collision loss.

Baselines of the paper's Table I on the same scene encoder: :mod:`multipark.model.baselines`
(``ModelConfig.kind``; :func:`build_model` / :func:`build_criterion` pick them).

Where the paper is vague, we chose (details in the named modules):

- anchors (:mod:`.anchors`): uniform segment lengths 1 / 5 / 9 m x steering-signed turn
  ``Σκ·Δs`` of +90°, +45°, 0, −45°, −90°, binned independently; class 15 = padding;
- chunk ranges (:mod:`.heads`, :class:`ModelConfig`): ``Δs ∈ [0.02, 1.25]`` m (segments of
  0.32-20 m with 16 pieces), ``|κ| ≤ κ_max = 1/R_min``, by a renormalised sigmoid;
- score / validity targets (:mod:`.targets`): CE in the GT gear's row on the matched class;
  at the pad slot after the last segment, the padding class in both rows and validity 0 for
  all queries; validity 1 for the winner of every real segment; the pad slot's start is
  jittered in training so that stopping is learnt near the target, not at one exact pose;
- positions (:mod:`.positional`): query PE of the start pose and key PE of the scene tokens
  both in the target slot frame;
- rollout and scores (:mod:`.multipark_model`): the first segment branches on the top-k
  queries of each gear, later segments are argmax with alternating gears; a candidate's score
  is its AR log-probability including the stop;
- outcome modalities (:mod:`.criterion`): one rollout per first-segment query, the winner
  being the GT-matched query of the GT first gear; endpoint ``x_t² + y_t² + 4·2(1 − cos ψ_t)``;
  collision ``Σ d²`` over obstacle points and waypoints, with ``outcome_weight`` 0.03.
"""

from multipark.model.anchors import AnchorSet
from multipark.model.build import build_anchors, build_criterion, build_model
from multipark.model.config import ModelConfig
from multipark.model.criterion import MultiParkCriterion
from multipark.model.ec_esdf import EgoESDF
from multipark.model.loss_config import LossConfig
from multipark.model.multipark_model import MultiPark
from multipark.model.paths import rollout_paths
from multipark.model.targets import SegmentTargets, build_targets

__all__ = ["AnchorSet", "EgoESDF", "LossConfig", "ModelConfig", "MultiPark", "MultiParkCriterion", "SegmentTargets",
           "build_anchors", "build_criterion", "build_model", "build_targets", "rollout_paths"]
