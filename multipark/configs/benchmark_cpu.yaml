# The paper's Tables I–V on our data, on a 2-core CPU (every field: multipark/benchmark/spec.py).
#   multipark benchmark --config benchmark_cpu --out runs/benchmark [--docs docs/results.md]
# Resumable: run the same command again after a kill; finished runs, plans and scores are kept.
# Kept in the repository (store, below): each finished run's weights and logs and every score, restored into
# a new OUT by the next call, on any machine, so that the spec's many hours of training add up run by run.
#
# Budget: every raster run takes the same number of optimizer steps (the camera runs of Table Ic take
# the camera checkpoint's: see there). A run whose method has a stage 2
# (argmax finetuning with the outcome loss: multipark, goalstatus, onlyreg, parkingmlp) trains
# stage1_steps of teacher forcing then stage2_steps of stage 2; a run without one (parkinge2e,
# transparking, transfuser, and the "w/o argmax finetuning" ablation) trains stage1_steps +
# stage2_steps steps of stage 1 (equal_steps). Batch, optimizer, data and noise are each base
# config's, which all share (multipark/configs/*_cpu.yaml).
# The ablations that change stage-2 settings only (Table III's modalities, "w/o imitation", "w/o
# endpoint") take the same stage-1 steps as `multipark`: they start their stage 2 from its stage1.pt
# (multipark/training/stage1_share.py), so each costs a stage 2, not a whole run.
# The budget is the shipped checkpoint's (multipark_cpu: 40000 + 300 steps), so that every method is
# compared converged as far as the shipped one is: about 80 min of optimizer steps a raster run on a
# 2-core AMD EPYC, so the whole spec is many hours; train it run by run (--runs NAME --train-only).
# The camera runs of Table Ic take the shipped camera checkpoint's budget instead (see there).
budget:
  stage1_steps: 40000
  stage2_steps: 300
  stage2_methods: [multipark, goalstatus, onlyreg, parkingmlp]
  equal_steps: true
seed: 0                    # training seed of every run (the suites use seed 1001, validation 1000)
# dotted overrides applied to every run before its own: none. Every base config is multipark_cpu's
# recipe (data and its supplement, perception noise with the unmarked lots, 2 data-parallel processes
# of batch 8, optimizer), so every method trains as the shipped checkpoint did, and the `multipark`
# run is the shipped checkpoint's own run (from_run below).
common: {}
suites:
  dir: runs/suites         # written by `multipark suites` semantics when missing
  count: 200               # scenes per difficulty written when missing
  scenes: 200              # all 200 per difficulty (95 % interval: about ±6 points on a rate near 0.7, ±3 near 0.95)
dlp:
  file: ../shared/data/dlp_dev.json   # skipped with a note when absent
  scenes: null             # all 125
planner:
  top_k: 15                # as `multipark plan --decoding rollout`'s default: every query of a gear, 30 candidates
  selection: null          # LearnedPlanner's candidate selection; null: its default
  decoding: rollout        # the paper's rollout, which every method has (`multipark plan` defaults to beam decoding)
expert:
  max_expansions: 6000     # as `multipark expert`'s default: the search budget per scene
  time_limit: 30.0         # the safety cap, as `multipark expert`'s default
  workers: 2
timing:
  scenes: 20               # Table II: the first 20 scenes of each suite (60), batch 1, one thread
  warmup: 3
figure:
  index: 0                 # the first scene of each test set
# Tables I and Ic's closed-loop (CL) columns: these runs' planners (built as for their plans) drive the
# simulated car as `multipark drive` does (speed profile, MPC tracking, replanning; a camera-mode planner
# sees images rendered from each replanning pose) on the fixed
# suites, scored on the executed trajectory; drive files OUT/plans/NAME/drives-SET.json.
# An empty list (or no section) switches it off; `--no-closed-loop` does for one call.
closed_loop:
  runs: [expert, multipark, multipark_cam]   # run names of this spec; "expert" is the expert planner
  scenes: 100              # the first 100 scenes of each suite (null: as many as the open loop uses; driving
                           # costs seconds a scene, so the closed loop takes half the open-loop scenes)
  workers: 2               # scenes driven in parallel
  replan: true             # replan at gear shifts, after drifting and after stopping short

# where and why the tables differ from the paper's: a hand-written file, included in results.md with a note when
# the tables it was written for have changed since (multipark/benchmark/discussion.py)
discussion: docs/results_discussion.md

# the finished runs (weights without optimizer state, logs) and the per-scene scores, kept in the repository and
# restored into OUT where it lacks them; a score counts when the weights and scenes it was made from are the
# current ones (their digests: multipark/benchmark/provenance.py, multipark/benchmark/store.py)
store: results/benchmark_cpu

# Each run: a base config and field overrides (dotted keys). Runs with identical effective configs
# are trained once (here multipark_no_occ is goalstatus: MultiPark without the OCC input).
runs:
  # the shipped checkpoint is this run's final weights (multipark train --config multipark_cpu --out
  # runs/multipark --export ...): taken, not trained again, as it records this very config. It holds no stage1.pt,
  # so the stage-2 ablations of Tables III and IV train their own stage 1 unless `from_run: runs/multipark`
  # names a run folder of this config that has one (multipark/benchmark/adopt.py)
  multipark: {base: multipark_cpu, from_run: multipark/assets/multipark_default.pt}
  parkinge2e: {base: parkinge2e_cpu}
  transparking: {base: transparking_cpu}
  transfuser: {base: transfuser_cpu}
  goalstatus: {base: goalstatus_cpu}
  parkingmlp: {base: parkingmlp_cpu}
  onlyreg: {base: onlyreg_cpu}
  # Table III: outcome loss on which modalities (multipark_cpu: all)
  multipark_outcome_none: {base: multipark_cpu, overrides: {loss.outcome_modalities: none}}
  multipark_outcome_winner: {base: multipark_cpu, overrides: {loss.outcome_modalities: winner}}
  multipark_outcome_non_winner: {base: multipark_cpu, overrides: {loss.outcome_modalities: non_winner}}
  # Table IV: loss components
  multipark_no_imitation: {base: multipark_cpu, overrides: {loss.imitation_weight: 0.0}}
  multipark_no_endpoint: {base: multipark_cpu, overrides: {loss.w_endpoint: 0.0}}
  multipark_no_argmax: {base: multipark_cpu, overrides: {stage2_steps: 0}}
  # Table V: perception inputs
  multipark_no_occ: {base: multipark_cpu, overrides: {model.use_occ: false}}
  multipark_no_psd: {base: multipark_cpu, overrides: {model.use_psd: false}}
  goalstatus_no_psd: {base: goalstatus_cpu, overrides: {model.use_psd: false}}
  parkinge2e_no_occ: {base: parkinge2e_cpu, overrides: {model.use_occ: false}}
  parkinge2e_no_psd: {base: parkinge2e_cpu, overrides: {model.use_psd: false}}
  # Table Ic: the same methods in camera mode (the paper's setting): four fisheye images in (the default rig),
  # the shared camera front end (multipark/model/camera_encoder.py), OCC / PSD heads supervised by the true
  # rasters; the datasets' camera images are rendered first where missing (multipark camera-data).
  # GoalStatus is MultiPark without the OCC input raster: in camera mode no method reads rasters, so it
  # has no camera row.
  # Budget: the shipped camera checkpoint's (multipark_camera: its camera options, 8500 steps of stage 1,
  # no stage 2, started from the raster model), not the raster runs' 40300 steps (at about 0.8 s a camera
  # step here, 40300 would take about 9 hours a run). MultiPark's camera run is the shipped camera
  # checkpoint's own run (started from the shipped raster weights, which are the `multipark` run's); each
  # other method's camera run starts from its own raster run's weights (init_from_run, trained first).
  multipark_cam: {base: multipark_camera, from_run: multipark/assets/multipark_camera.pt,
                  overrides: {stage1_steps: 8500, stage2_steps: 0}}
  parkinge2e_cam: {base: parkinge2e_cpu, init_from_run: parkinge2e, overrides: &camera {
      model.input_mode: camera, model.camera_rig: default, model.camera_backbone: mbconv,
      model.camera_channels: [16, 24, 40], model.camera_features: 32, model.camera_merge: mean,
      model.camera_heights: [0.0, 0.5, 1.0], model.dropout: 0.1, stage1_steps: 8500, stage2_steps: 0}}
  transparking_cam: {base: transparking_cpu, init_from_run: transparking, overrides: *camera}
  transfuser_cam: {base: transfuser_cpu, init_from_run: transfuser, overrides: *camera}
  parkingmlp_cam: {base: parkingmlp_cpu, init_from_run: parkingmlp, overrides: *camera}
  onlyreg_cam: {base: onlyreg_cpu, init_from_run: onlyreg, overrides: *camera}

# Each table: rows as "label: run"; "expert" is the expert planner (Table I's reference row).
tables:
  I:
    rows:
      Expert (reference): expert
      ParkingE2E: parkinge2e
      TransParking: transparking
      TransFuser: transfuser
      GoalStatus: goalstatus
      ParkingMLP: parkingmlp
      OnlyReg: onlyreg
      MultiPark: multipark
    paper_succ: {ParkingE2E: 0.6453, TransParking: 0.5933, TransFuser: 0.1134, GoalStatus: 0.4680,
                        ParkingMLP: 0.7304, OnlyReg: 0.7470, MultiPark: 0.7895}   # the paper's Table I
  Ic:
    rows:
      Expert (reference): expert
      ParkingE2E: parkinge2e_cam
      TransParking: transparking_cam
      TransFuser: transfuser_cam
      ParkingMLP: parkingmlp_cam
      OnlyReg: onlyreg_cam
      MultiPark: multipark_cam
    paper_succ: {ParkingE2E: 0.6453, TransParking: 0.5933, TransFuser: 0.1134, ParkingMLP: 0.7304, OnlyReg: 0.7470,
                 MultiPark: 0.7895}   # the paper's Table I (camera input, its only setting)
  II:
    rows:
      ParkingE2E: parkinge2e
      TransParking: transparking
      OnlyReg: onlyreg
      MultiPark: multipark
    reference: MultiPark
  III:
    rows:
      no modality: multipark_outcome_none
      winner: multipark_outcome_winner
      non-winner: multipark_outcome_non_winner
      all modalities: multipark
  IV:
    rows:
      w/o imitation: multipark_no_imitation
      w/o endpoint: multipark_no_endpoint
      w/o argmax finetuning: multipark_no_argmax
      full training: multipark
  V:
    rows:
      GoalStatus full (= w/o OCC): goalstatus
      GoalStatus w/o PSD: goalstatus_no_psd
      ParkingE2E full: parkinge2e
      ParkingE2E w/o OCC: parkinge2e_no_occ
      ParkingE2E w/o PSD: parkinge2e_no_psd
      MultiPark full: multipark
      MultiPark w/o OCC: multipark_no_occ
      MultiPark w/o PSD: multipark_no_psd
