# A supplement to the default dataset: extreme parallel slots only, the cell the default dataset
# solves least often (1492 of 1815 scenes kept; docs/benchmarks/dataset.md) and the shipped
# planner parks least often. Its own seed (1), so none of its lots is one of the default dataset's;
# a larger expert budget, so that more of the tight exits and K-turns are found.
# Build it alone with:  multipark dataset --config multipark/configs/dataset_extreme_parallel.yaml --out runs/data/extreme_parallel --workers 2
# (multipark train --config multipark_cpu builds it when missing, as data.extra_train names it).
dataset:
  scenes: 2400
  seed: 1
  difficulty_mix: {extreme: 1.0}
  type_mix: {parallel: 1.0}
  shard_size: 48
  expert_max_expansions: 12000
  expert_time_limit: 30.0
  shift_starts: true
  along_starts: 1
  max_segments: 12
  pieces: 16
  far_start_share: 0.4
  far_start_along: 14.0
