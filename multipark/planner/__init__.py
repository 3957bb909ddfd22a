"""Planners that turn scenes into plans: the learned MultiPark planner (and, in :mod:`multipark.expert`, the expert)."""
