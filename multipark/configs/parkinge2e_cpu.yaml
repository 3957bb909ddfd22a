# ParkingE2E (paper Table I): coordinate tokens decoded greedily by a causal transformer on the
# MultiPark scene encoder (multipark/model/baselines/parking_e2e.py); CE on the GT path's tokens.
#   multipark train --config parkinge2e_cpu --out runs/parkinge2e
# Same data, steps, batch and optimizer as multipark_cpu.yaml (every method trains on the same data
# with the same budget); stage 2 keeps the baseline's own losses at stage2_lr unless noted.
# Everything not set here is multipark_cpu.yaml's (base:); every field is documented in
# multipark/training/config.py, multipark/model/config.py, multipark/model/loss_config.py and
# multipark/model/baselines/.
base: multipark_cpu
model:
  kind: parkinge2e
  path_points: 30          # GT path subsampled to 30 points
  coord_bins: 200          # 0.2 m bins in x, 0.16 m in y
