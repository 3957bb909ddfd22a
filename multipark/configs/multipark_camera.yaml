# MultiPark in camera mode, default CPU configuration: the shipped camera checkpoint is trained with
#   multipark train --config multipark_camera --out runs/multipark_camera --export multipark/assets/multipark_camera.pt
# (resumable: add --resume). Everything not named here is multipark_cpu's: the same datasets, whose
# camera images (the default rig: four 160 x 96 fisheye cameras) are rendered first where missing
# (multipark camera-data, resumable), the same batches, losses and schedule.
# The network reads only the images and the target-slot channel (the user's pick); its OCC and PSD
# heads are supervised by the true rasters (docs/camera_mode.md). It starts from the shipped raster
# model's weights (init_from, multipark/training/warm_start.py): the decoder, the heads and the BEV
# encoder past its first convolution start trained; the image backbone and the encoder's first
# convolution (33 camera-feature channels instead of 3 rasters) start fresh.
# The camera options were chosen on a tuning set (docs/benchmarks/camera_options_ab.md): the multi-plane
# IPM (camera_heights), and token_pool 2 so that the whole decoder starts from the raster model.
# 8500 steps: 119 min of optimizer steps on a 2-core AMD EPYC at about 0.84 s a step (its card); the same
# machine ran this recipe with loss.occ_kind_weight 3 at about 1.02 s a step on another day (docs/benchmarks/camera_options_ab.md).
base: multipark_cpu
model:
  input_mode: camera
  camera_rig: default
  camera_backbone: mbconv  # EfficientNet's MBConv blocks at CPU scale (multipark/model/camera_backbone.py)
  camera_channels: [16, 24, 40]
  camera_features: 32
  camera_merge: mean
  camera_heights: [0.0, 0.5, 1.0]  # image features sampled on three planes above the floor (multi-plane IPM)
  token_pool: 2            # scene tokens pooled from 2 x 2 feature cells, as the raster model it starts from
  dropout: 0.1
stage1_steps: 8500
stage2_steps: 0            # no argmax finetuning: the steps go to perception
init_from: multipark_default.pt  # the shipped raster model (multipark/assets); tensors of another shape
                                 # (the encoder's first convolution) start fresh
