# TransFuser (paper Table I): a GRU decoder of differential waypoints conditioned on the target point, on
# the MultiPark scene encoder (multipark/model/baselines/transfuser.py); L1 on the GT path's waypoints.
#   multipark train --config transfuser_cpu --out runs/transfuser
# Same data, steps, batch and optimizer as multipark_cpu.yaml (every method trains on the same data
# with the same budget); stage 2 keeps the baseline's own losses at stage2_lr unless noted.
# Everything not set here is multipark_cpu.yaml's (base:); every field is documented in
# multipark/training/config.py, multipark/model/config.py, multipark/model/loss_config.py and
# multipark/model/baselines/.
base: multipark_cpu
model:
  kind: transfuser
  path_points: 30          # GT path subsampled to 30 points
