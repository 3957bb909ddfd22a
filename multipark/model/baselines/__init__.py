"""Baselines of the paper's Table I as decoders on the MultiPark scene encoder (DESIGN.md §4).

Each is selected by ``ModelConfig.kind`` (``multipark/configs/<name>_cpu.yaml``: the data and
budget of ``multipark_cpu.yaml``), built by :mod:`multipark.model.build`, trained by the same
train loop and offers ``encode(bev, target_pose, images)`` and
``generate(bev, target_pose, top_k, images, scene)`` with the keys of :meth:`MultiPark.generate`,
so ``rollout_paths``, validation and the learned and camera planners (which build whatever kind a
checkpoint's config names) use it unchanged. Every kind takes either input mode
(``ModelConfig.input_mode``): the rasters, or the camera images (``images``, ``(B, C, 3, H, W)``) and
the target channel, read by the shared scene encoder (GoalStatus, which drops the OCC input, is raster only):

- ``parkinge2e`` (:mod:`.parking_e2e`): x/y coordinate tokens, causal decoder, greedy decoding;
- ``onlyreg`` (:mod:`.only_reg`): MultiPark with one regression query per gear, no score head;
- ``goalstatus``: no module of its own: MultiPark with ``use_occ: false`` (PSD and target only);
- ``parkingmlp`` (:mod:`.parking_mlp`): MLP regressing K scored paths, WTA, outcome terms;
- ``transfuser`` (:mod:`.transfuser`): GRU of differential waypoints towards the target point;
- ``transparking`` (:mod:`.trans_parking`): dual x / y token streams, interactive self-attention.

The waypoint baselines are supervised with one GT path and return gear segments through the
adapter of :mod:`.waypoint_path`; their criteria derive from :class:`.path_criterion.PathCriterion`.
"""
