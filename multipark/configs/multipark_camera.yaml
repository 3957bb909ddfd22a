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
# The shipped camera checkpoint was warm-started from the raster checkpoint shipped at commit c936334
# (git show c936334:multipark/assets/multipark_default.pt > old.pt; init_from: old.pt reproduces it).
# 6500 steps at about 0.88 s each on 2 cores (18 samples/s): about 95 min of optimizer steps.
base: multipark_cpu
model:
  input_mode: camera
  camera_rig: default
  camera_backbone: mbconv  # EfficientNet's MBConv blocks at CPU scale (multipark/model/camera_backbone.py)
  camera_channels: [16, 24, 40]
  camera_features: 32
  camera_merge: mean
  token_pool: 1            # the shipped camera checkpoint's network: one token per feature cell (25 x 20 + 1)
  dropout: 0.1             # and dropout 0.1, as the raster default it was warm-started from had then
stage1_steps: 6500
init_from: multipark_default.pt  # the shipped raster model (multipark/assets); tensors of another shape
                                 # (the token projection of a token_pool 2 model) start fresh
