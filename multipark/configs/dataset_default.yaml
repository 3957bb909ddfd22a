# The default training dataset (the one the shipped checkpoint trains on).
# Build it alone with:  multipark dataset --config multipark/configs/dataset_default.yaml --out runs/data/train --workers 2
# (multipark train --config multipark_cpu builds it when missing). Every field: multipark/dataset/config.py.
# The mix gives the hard cells more scenes. Its rule, measured on the tuning set (seed 2024, 60 mixed
# scenes per difficulty; never the fixed suites) with the previous shipped checkpoint: each share
# proportional to the failure rate there plus a floor of 0.25 (benchmarks/data_mix.py, its output in
# docs/benchmarks/data_mix.md). Failure by difficulty 0.02 / 0.18 / 0.55 gives 0.18 / 0.29 / 0.53; by
# slot type (perpendicular 0.15, parallel 0.47, angled 0.14) 0.27 / 0.48 / 0.26; rounded to 0.05,
# summing to 1, leaning to the previous mix (0.35 / 0.35 / 0.30 and 0.4 / 0.3 / 0.3) where between.
dataset:
  scenes: 8000
  seed: 0
  difficulty_mix: {normal: 0.20, complex: 0.30, extreme: 0.50}
  type_mix: {perpendicular: 0.30, parallel: 0.45, angled: 0.25}
  shard_size: 48
  expert_max_expansions: 6000   # the expert's search budget per scene: the same config gives the same shards
  expert_time_limit: 30.0       # a safety cap only (scenes where it fires are counted)
  shift_starts: true
  along_starts: 1
  max_segments: 12
  pieces: 16
  far_start_share: 0.4          # 40 % of the lots start farther along the aisle (real lots: 5-17 m away)
  far_start_along: 14.0
