# TransParking (paper Table I): dual x / y token streams decoded in lockstep with interactive self-attention,
# on the MultiPark scene encoder (multipark/model/baselines/trans_parking.py); CE on both streams.
#   multipark train --config transparking_cpu --out runs/transparking
# Same data, steps, batch and optimizer as multipark_cpu.yaml (every method trains on the same data
# with the same budget); stage 2 keeps the baseline's own losses at stage2_lr unless noted.
# Everything not set here is multipark_cpu.yaml's (base:); every field is documented in
# multipark/training/config.py, multipark/model/config.py, multipark/model/loss_config.py and
# multipark/model/baselines/.
base: multipark_cpu
model:
  kind: transparking
  path_points: 30          # GT path subsampled to 30 points
  coord_bins: 200          # 0.2 m bins in x, 0.16 m in y
