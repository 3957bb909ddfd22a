# The default training dataset (the one the shipped checkpoint trains on).
# Build it alone with:  multipark dataset --config multipark/configs/dataset_default.yaml --out runs/data/train --workers 2
# (multipark train --config multipark_cpu builds it when missing). Every field: multipark/dataset/config.py.
dataset:
  scenes: 5000
  seed: 0
  difficulty_mix: {normal: 0.35, complex: 0.35, extreme: 0.30}
  type_mix: {perpendicular: 0.4, parallel: 0.3, angled: 0.3}
  shard_size: 48
  expert_max_expansions: 6000   # the expert's search budget per scene: the same config gives the same shards
  expert_time_limit: 30.0       # a safety cap only (scenes where it fires are counted)
  shift_starts: true
  along_starts: 1
  max_segments: 8
  pieces: 16
