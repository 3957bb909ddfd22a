# ParkingMLP (paper Table I): an MLP on pooled scene features regressing K paths with scores
# (multipark/model/baselines/parking_mlp.py); WTA + score CE, the outcome terms in stage 2.
#   multipark train --config parkingmlp_cpu --out runs/parkingmlp
# Same data, steps, batch and optimizer as multipark_cpu.yaml (every method trains on the same data
# with the same budget); stage 2 keeps the baseline's own losses at stage2_lr unless noted.
# Every field is documented in multipark/training/config.py, multipark/model/config.py,
# multipark/model/loss_config.py and multipark/model/baselines/.
data:
  train_dir: runs/data/train
  train_dataset: dataset_default
  val_dir: runs/data/val
  val_scenes: 120
  workers: 2
  max_points: 512
model:
  bev_height: 200
  bev_width: 160
  bev_resolution: 0.2
  bev_x_max: 20.0
  bev_y_max: 16.0
  in_channels: 3
  use_occ: true            # false: ablation "w/o OCC"
  use_psd: true            # false: ablation "w/o PSD"
  encoder_channels: [16, 32, 64]   # 3 stride-2 stages -> 25 x 20 scene tokens
  d_model: 64
  n_heads: 4
  n_dec_layers: 4
  ffn_dim: 256
  dropout: 0.1
  attn_dropout: 0.0
  pe_min_period: 1.0
  pe_max_period: 200.0
  n_lon: 3
  n_lat: 5
  n_segments: 8
  n_pieces: 16
  ds_min: 0.02
  ds_max: 1.25
  kappa_max: 0.25          # 1 / R_min of the vehicle
  anchor_length_min: 1.0
  anchor_length_max: 9.0
  anchor_turn_max: 1.5707963267948966
  kind: parkingmlp
  path_points: 30
  n_paths: 6
loss:
  w_waypoint: 1.0
  w_curvature: 1.0
  w_score: 1.0
  w_validity: 1.0
  smooth_l1_beta: 0.1
  stop_jitter_pos: 0.15
  stop_jitter_yaw: 0.03
  w_occ: 1.0
  w_psd: 1.0
  heatmap_loss: bce
  focal_alpha: 0.25
  focal_gamma: 2.0
  imitation_weight: 1.0    # 0: ablation "w/o imitation"
  outcome_weight: 0.02     # with these weights the outcome gradients are about as large as the imitation ones
  w_endpoint: 1.0          # 0: ablation "w/o endpoint"
  w_collision: 5.0
  endpoint_heading_weight: 4.0
  endpoint_delta: 1.0      # Huber endpoint loss; null: the literal squared error (multipark/model/outcome.py)
  collision_per_pose: true # collision loss per driven waypoint; false: the literal sum
  outcome_modalities: all  # none | winner | non_winner | all
  rollout_top_k: 3         # 15 = every non-padding query (the paper's "all modalities")
  esdf_mode: grid
  esdf_resolution: 0.05
noise:
  enabled: true
  drop_prob: 0.3
  drop_blob_prob: 0.3
  shift_prob: 0.3
  shift_max_px: 2
  slot_jitter_prob: 0.3
  slot_jitter_max_px: 1
  psd_drop_prob: 0.3       # unmarked lots, as in multipark_cpu
vehicle: {}                # the default vehicle (DESIGN.md §5)
seed: 0
device: cpu
num_threads: 2
batch_size: 16
num_workers: 0
stage1_steps: 7000
stage2_steps: 400          # 0: ablation "w/o argmax finetuning"
lr: 0.0005
stage2_lr: 0.0001
min_lr_ratio: 0.05
warmup_steps: 200
weight_decay: 0.01
betas: [0.9, 0.999]
grad_clip: 1.0
log_every: 20
val_every: 500
val_max_samples: 256
val_batch_size: 32
val_top_k: 1
ckpt_every: 250
stop_at_step: null
progress: true
