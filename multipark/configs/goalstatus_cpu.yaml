# GoalStatus (paper Table I): the MultiPark decoder fed PSD and target only (the OCC input channel
# zeroed, model.use_occ: false); everything else as multipark_cpu.yaml, both stages.
#   multipark train --config goalstatus_cpu --out runs/goalstatus
# Same data, steps, batch and optimizer as multipark_cpu.yaml (every method trains on the same data
# with the same budget); stage 2 keeps the baseline's own losses at stage2_lr unless noted.
# Everything not set here is multipark_cpu.yaml's (base:); every field is documented in
# multipark/training/config.py, multipark/model/config.py, multipark/model/loss_config.py and
# multipark/model/baselines/.
base: multipark_cpu
model:
  use_occ: false           # GoalStatus: no OCC input
