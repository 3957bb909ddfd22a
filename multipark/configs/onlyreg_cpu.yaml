# OnlyReg (paper Table I): MultiPark without the classification head, one regression query per gear
# (multipark/model/baselines/only_reg.py); stage 2 is MultiPark's argmax finetuning on its rollouts.
#   multipark train --config onlyreg_cpu --out runs/onlyreg
# Same data, steps, batch and optimizer as multipark_cpu.yaml (every method trains on the same data
# with the same budget); stage 2 keeps the baseline's own losses at stage2_lr unless noted.
# Everything not set here is multipark_cpu.yaml's (base:); every field is documented in
# multipark/training/config.py, multipark/model/config.py, multipark/model/loss_config.py and
# multipark/model/baselines/.
base: multipark_cpu
model:
  kind: onlyreg
  n_lon: 1                 # one query per gear
  n_lat: 1
loss:
  rollout_top_k: 1         # one chain per first gear
