# ParkingMLP (paper Table I): an MLP on pooled scene features regressing K paths with scores
# (multipark/model/baselines/parking_mlp.py); WTA + score CE, the outcome terms in stage 2.
#   multipark train --config parkingmlp_cpu --out runs/parkingmlp
# Same data, steps, batch and optimizer as multipark_cpu.yaml (every method trains on the same data
# with the same budget); stage 2 keeps the baseline's own losses at stage2_lr unless noted.
# Everything not set here is multipark_cpu.yaml's (base:); every field is documented in
# multipark/training/config.py, multipark/model/config.py, multipark/model/loss_config.py and
# multipark/model/baselines/.
base: multipark_cpu
model:
  kind: parkingmlp
  path_points: 30          # waypoints per path
  n_paths: 6               # anchor-free paths, each with a score
