"""The paper's metrics (DESIGN.md §3): per-scene scores, aggregation, evaluation and table."""

from multipark.metrics.aggregate import aggregate
from multipark.metrics.evaluate import evaluate, match_plans
from multipark.metrics.report import format_table
from multipark.metrics.scene_metrics import cover_rate, pose_offsets, score_plan
from multipark.metrics.validity import path_problems

__all__ = ["aggregate", "evaluate", "match_plans", "format_table", "cover_rate", "pose_offsets", "score_plan",
           "path_problems"]
