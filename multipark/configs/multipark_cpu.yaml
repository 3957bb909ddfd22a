# MultiPark, default CPU configuration: the one the shipped checkpoint is trained with.
#   multipark train --config multipark_cpu --out runs/multipark --export multipark/assets/multipark_default.pt
# builds the default dataset (multipark/configs/dataset_default.yaml), its extreme-parallel supplement
# (multipark/configs/dataset_extreme_parallel.yaml) and the validation set when missing, then trains in
# 2 data-parallel processes of 1 CPU thread each (global batch 16, batches grouped by path length):
# 40000 steps of teacher forcing, then 300 steps of argmax finetuning (stage 2: the outcome losses on
# the model's own rollout; the minutes: multipark/assets/MODEL_CARD.md).
# The supplement and the 40000 steps (instead of the default dataset alone and 28000) were chosen on two
# tuning sets (seeds 2024 and 3030, 100 mixed scenes per level each, never the fixed suites;
# benchmarks/bench_beam.py, docs/benchmarks/supplement_tuning.md) by a rule written before the run
# finished: the default planner parks 0.93 / 0.97 of the complex and 0.71 / 0.79 of the extreme scenes
# with them, 0.93 / 0.97 and 0.73 / 0.73 without (differences within the sets' noise of about ±9 points).
# Stage 2 was chosen on the same sets for the 28000-step run (docs/benchmarks/retrain_tuning.md): 300
# steps against none or 600. stage2_steps: 0 is the ablation "w/o argmax finetuning".
# Every field is documented in multipark/training/config.py, multipark/training/data_spec.py,
# multipark/model/config.py, multipark/model/loss_config.py and multipark/training/perception_noise.py.
data:
  train_dir: runs/data/train
  train_dataset: dataset_default
  val_dir: runs/data/val
  val_scenes: 120
  workers: 2
  max_points: 512
  extra_train:             # read with train_dir: extreme parallel scenes, the hardest cell (the recipe's header)
    - {dir: runs/data/extreme_parallel, dataset: dataset_extreme_parallel}
model:
  bev_height: 200
  bev_width: 160
  bev_resolution: 0.2
  bev_x_max: 20.0
  bev_y_max: 16.0
  in_channels: 3
  use_occ: true            # false: ablation "w/o OCC"
  use_psd: true            # false: ablation "w/o PSD"
  encoder_channels: [16, 32, 64]   # 3 stride-2 stages -> 25 x 20 feature cells (the OCC / PSD heads read them)
  token_pool: 2            # scene tokens from 2 x 2 cells: 13 x 10 + 1 tokens (docs/benchmarks/train.md)
  d_model: 64
  n_heads: 4
  n_dec_layers: 4
  ffn_dim: 256
  dropout: 0.0             # 0.1 costs a quarter of a stage-1 step on this CPU (docs/benchmarks/train.md)
  attn_dropout: 0.0
  encoder_bf16: true       # the BEV encoder under bfloat16 autocast (docs/benchmarks/train.md)
  pe_min_period: 1.0
  pe_max_period: 200.0
  n_lon: 3
  n_lat: 5
  n_segments: 12           # the dataset keeps expert paths of up to 12 gear segments
  n_pieces: 16
  ds_min: 0.02
  ds_max: 1.25
  kappa_max: 0.25          # 1 / R_min of the vehicle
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
  psd_drop_prob: 0.3       # erase the slot markings of 30 % of the samples: unmarked lots, as in DLP
vehicle: {}                # the default vehicle (DESIGN.md §5)
seed: 0
device: cpu
num_threads: 1
batch_size: 8              # per process: global batch 16
processes: 2               # data-parallel processes (docs/benchmarks/train.md)
num_workers: 0
length_grouping: 10        # batches of similar path lengths: 4.2 instead of 6.6 decoded contexts per sample (multipark/training/batching.py)
stage1_steps: 40000
stage2_steps: 300          # argmax finetuning (header); 0 = "w/o argmax finetuning"
lr: 0.0005
stage2_lr: 0.0001
min_lr_ratio: 0.05
warmup_steps: 200
weight_decay: 0.01
betas: [0.9, 0.999]
grad_clip: 1.0
log_every: 20
val_every: 2000
val_max_samples: 256
val_batch_size: 32
val_top_k: 1
ckpt_every: 250
stop_at_step: null
progress: true
