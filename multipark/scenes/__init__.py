"""Scenes: the data model (:mod:`.model`) and the procedural garage engine (:mod:`.generator`)."""

from multipark.scenes.model import DIFFICULTIES, OBSTACLE_KINDS, SLOT_TYPES, Obstacle, Scene, Slot, Target

__all__ = ["DIFFICULTIES", "OBSTACLE_KINDS", "SLOT_TYPES", "Obstacle", "Scene", "Slot", "Target"]
