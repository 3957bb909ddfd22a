# Test-time perception errors for the raster planner (multipark plan --perception-errors):
# the rasters a perception stack would deliver, not the exact ones. Same fields as the training
# noise (multipark/training/perception_noise.py, NoiseConfig); here every scene loses some
# obstacles and has its obstacles misplaced, and half the scenes have jittered slots and no
# slot markings but the target's. Drawn per scene from --perception-seed and the scene id.
enabled: true
drop_prob: 1.0          # every scene loses obstacle blobs ...
drop_blob_prob: 0.15    # ... each with this probability (a missed car, pillar or wall piece)
shift_prob: 1.0         # every scene's obstacles are misplaced ...
shift_max_px: 2         # ... by up to 2 cells (0.4 m) per axis
slot_jitter_prob: 0.5   # half the scenes see the slot markings and the target channel off (the target pose stays exact) ...
slot_jitter_max_px: 1   # ... by up to 1 cell (0.2 m) per axis
psd_drop_prob: 0.5      # half the scenes have no slot markings but the target slot's
