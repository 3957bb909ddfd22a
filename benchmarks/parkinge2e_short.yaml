# ParkingE2E trained briefly, for timing its greedy decoding (benchmarks/bench_latency.py): the packaged
# parkinge2e_cpu config with 2500 steps, not the benchmark budget. It decodes all 62 token positions
# as a converged model does (every training path has 30 points), so its network time is a converged one's.
#   multipark train --config benchmarks/parkinge2e_short.yaml --out runs/parkinge2e_short --export runs/parkinge2e_short/weights.pt
base: parkinge2e_cpu
stage1_steps: 2500
val_every: 2500
