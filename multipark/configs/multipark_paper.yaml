# MultiPark at the paper's scale (Implementation Details): 800 x 400 BEV at 0.05 m,
# batch 32, AdamW, 4 decoder layers, D = 64, 4 heads, 2 x 16 queries, outcome loss over all
# modalities (every non-padding first-segment query of both gears starts a rollout).
# For GPUs: `torchrun --nproc_per_node=N` runs data-parallel with NCCL (batch_size is per process).
# Step counts are ours (the paper does not give them).
model:
  bev_height: 800
  bev_width: 400
  bev_resolution: 0.05
  bev_x_max: 20.0
  bev_y_max: 10.0
  in_channels: 3
  use_occ: true
  use_psd: true
  encoder_channels: [32, 64, 96, 128]   # 4 stride-2 stages -> 50 x 25 scene tokens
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
  kappa_max: 0.25
  anchor_length_min: 1.0
  anchor_length_max: 9.0
  anchor_turn_max: 1.5707963267948966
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
  heatmap_loss: focal
  focal_alpha: 0.25
  focal_gamma: 2.0
  imitation_weight: 1.0
  outcome_weight: 0.03
  w_endpoint: 1.0
  w_collision: 1.0
  endpoint_heading_weight: 4.0
  outcome_modalities: all
  rollout_top_k: 15
  esdf_mode: grid
  esdf_resolution: 0.05
noise:
  enabled: true
  drop_prob: 0.3
  drop_blob_prob: 0.3
  shift_prob: 0.3
  shift_max_px: 8
  slot_jitter_prob: 0.3
  slot_jitter_max_px: 4
vehicle: {}
seed: 0
device: auto
num_threads: 0
batch_size: 32
num_workers: 8
stage1_steps: 60000
stage2_steps: 10000
lr: 0.0005
stage2_lr: 0.0001
min_lr_ratio: 0.05
warmup_steps: 1000
weight_decay: 0.01
betas: [0.9, 0.999]
grad_clip: 1.0
log_every: 50
val_every: 5000
val_max_samples: 1024
val_batch_size: 64
val_top_k: 1
ckpt_every: 1000
stop_at_step: null
progress: true
