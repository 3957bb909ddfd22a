"""The paper's metrics (DESIGN.md §3): per-scene scores, aggregation, evaluation and table."""

from multipark.metrics.aggregate import aggregate
from multipark.metrics.evaluate import evaluate, match_plans
from multipark.metrics.report import format_table
from multipark.metrics.scene_metrics import pose_offsets, score_plan

__all__ = ["aggregate", "evaluate", "match_plans", "format_table", "pose_offsets", "score_plan"]
