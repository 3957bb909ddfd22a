"""MultiPark in camera mode: plans from surround-view images, never from the scene (paper's onboard setting).

A :class:`CameraPlanner` is handed :class:`~multipark.planner.observation.CameraObservation`
objects only: images, rig, start, the picked slot and the vehicle. It builds the one raster
channel a user's pick gives (the target slot, filled), runs the network on the images, and
thresholds the network's *own* OCC head into the occupancy that the beam search and the safety
selection test against (:class:`~multipark.planner.selection.CandidateSelector`). Nothing else
is read: no scene polygons, no true rasters. :class:`CameraPipeline` puts a
:class:`~multipark.planner.camera_sensor.CameraSensor` in front of it so that it drives like any
planner (``plan(scene)``): the sensor renders, the planner sees what was rendered. A baseline's
camera-mode checkpoint plans here too (same scene encoder); a network without segment queries
decodes by its own ``generate`` (``decoding: rollout``).

Differences from the raster planner (:class:`~multipark.planner.learned.LearnedPlanner`):

- the start is not refused when the perceived OCC overlaps the car's footprint (a false
  positive of the network would then block every plan); such a start makes every candidate
  unsafe, which the selection then ranks by the remaining keys;
- the scene's bounds are not checked (a car does not know them); the vehicle still must be the
  one the network was trained for.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from multipark.bev.grid import Grid
from multipark.bev.raster import fill_polygons
from multipark.data.features import bev_config_of
from multipark.geometry.se2 import relative
from multipark.io.errors import InputError
from multipark.plan import Candidate, Plan
from multipark.planner.beam import BeamConfig
from multipark.planner.camera_sensor import CameraSensor
from multipark.planner.learned import (
    DEFAULT_CHECKPOINT,
    _to_world,
    check_planner_options,
    decoder_setup,
    load_runtime_model,
)
from multipark.planner.observation import CameraObservation
from multipark.planner.selection import CandidateSelector, SelectionConfig, unsafe_refusal
from multipark.planner.start_check import vehicle_mismatch
from multipark.scenes.model import Scene

# The probability from which a cell of a camera network's own OCC head counts as occupied for the
# beam and the safety selection (``occ_threshold``, ``multipark plan --occ-threshold``) by default.
# Chosen for the shipped camera checkpoint on a tuning set by the rule written before its results
# (docs/benchmarks/camera_threshold.md's rule, applied in docs/benchmarks/camera_options_ab.md:
# benchmarks/bench_camera_planning.py, seed 2024, 100 scenes a level, thresholds 0.1-0.7): 0.1 parked
# 0.68 of the 300 scenes with a collision rate of 0.18; 0.4 parked 0.66 (within 0.02) but collided 0.33,
# 0.3 0.65 / 0.32. 0.1 is the grid's lowest threshold. It costs plan time in the hard scenes (more
# candidates fail the selection): median 425 ms against 123 ms at 0.3 on the tuning set's complex scenes.
CAMERA_OCC_THRESHOLD = 0.1


class CameraPlanner:
    """A camera-mode checkpoint behind a planner that reads observations only (module docstring).

    Args: as :class:`~multipark.planner.learned.LearnedPlanner` (``max_candidates`` too), plus ``occ_threshold``, the
    probability from which a cell of the network's OCC map counts as occupied, and ``runtime``
    (``"torch"`` or ``"onnx"``, as there).

    Raises:
        InputError: the checkpoint is not a camera-mode network; an OCC threshold outside (0, 1].
    """

    def __init__(self, checkpoint: str | Path | None = None, top_k: int | None = None, device: str = "cpu",
                 selection: str = "safety", selection_config: SelectionConfig = SelectionConfig(),
                 decoding: str = "auto", beam_config: BeamConfig = BeamConfig(), occ_threshold: float = CAMERA_OCC_THRESHOLD,
                 runtime: str = "torch", max_candidates: int | None = None):
        check_planner_options(top_k, selection, decoding, max_candidates)
        if not 0.0 < occ_threshold <= 1.0:
            raise InputError(f"the OCC threshold is a probability in (0, 1], got {occ_threshold}",
                             field="--occ-threshold")
        path = Path(checkpoint) if checkpoint is not None else DEFAULT_CHECKPOINT
        loaded = load_runtime_model(path, device, runtime)
        if loaded.config.input_mode != "camera":
            raise InputError("not a camera-mode checkpoint (model.input_mode is "
                             f"{loaded.config.input_mode!r}); plan it with the raster planner", file=str(path))
        self.model, self.model_config, self.vehicle = loaded.model, loaded.config, loaded.vehicle
        self.runtime = runtime
        self.name = f"{loaded.config.method}-camera"
        self.checkpoint = path
        self.device = torch.device(device)
        self.max_candidates = max_candidates
        self.bev = bev_config_of(loaded.config)
        self.camera_names = tuple(self.model.encoder.camera.camera_names)
        self.selection, self.selection_config = selection, selection_config
        self.occ_threshold = occ_threshold
        self.decoding, self.top_k, self.beam = decoder_setup(self.model, loaded.config.pad_index, decoding, top_k,
                                                             beam_config)

    # ------------------------------------------------------------------ inputs
    def inputs(self, obs: CameraObservation) -> dict[str, torch.Tensor]:
        """The network inputs of one observation: ``bev`` ``(1, 3, H, W)`` (only its target channel
        is drawn: the picked slot, filled; the OCC/PSD channels are zeros and never read),
        ``target_pose`` ``(1, 3)`` in the ego frame, ``images`` ``(1, C, 3, H_img, W_img)`` uint8."""
        if tuple(obs.camera_names) != self.camera_names:
            raise ValueError(f"scene {obs.scene_id}: cameras {list(obs.camera_names)} are not the rig the "
                             f"network was trained with ({list(self.camera_names)})")
        grid = Grid.ego(self.bev, obs.start)
        bev = np.zeros((3, *grid.shape), dtype=np.float32)
        bev[2] = fill_polygons(grid, [np.asarray(obs.target_corners, dtype=float)])
        target = relative(np.asarray(obs.start, dtype=float), np.asarray(obs.target_pose, dtype=float))
        return {"bev": torch.from_numpy(bev)[None].to(self.device),
                "target_pose": torch.as_tensor(target, dtype=torch.float32)[None].to(self.device),
                "images": torch.from_numpy(np.asarray(obs.images))[None].to(self.device)}

    def perceived_occ(self, occ_logits: torch.Tensor) -> np.ndarray:
        """``(H, W)`` logits of the network's OCC head -> the 0/1 occupancy the planner tests against."""
        return (torch.sigmoid(occ_logits.float()) >= self.occ_threshold).float().cpu().numpy()

    # ------------------------------------------------------------------ planning
    def refusal(self, obs: CameraObservation) -> str | None:
        """Why ``obs`` is not planned at all (another vehicle than the network's), or ``None``."""
        return vehicle_mismatch(obs.vehicle, self.vehicle)

    def candidates(self, inputs: list[dict[str, torch.Tensor]]) -> tuple[list[list[Candidate]], list[np.ndarray]]:
        """Per observation, its non-empty candidates (ego frame) best first, and the perceived OCC."""
        cands, occ, _ = self.ranked(inputs)
        return cands, occ

    @torch.no_grad()
    def ranked(self, inputs: list[dict[str, torch.Tensor]]) -> tuple[list[list[Candidate]], list[np.ndarray],
                                                                     list[CandidateSelector]]:
        """:meth:`candidates`, and each observation's selector (on its perceived OCC)."""
        from multipark.model.paths import rollout_paths

        bev = torch.cat([f["bev"] for f in inputs])
        target = torch.cat([f["target_pose"] for f in inputs])
        images = torch.cat([f["images"] for f in inputs])
        scene = self.model.encode(bev, target, images)
        occ = [self.perceived_occ(o) for o in scene["occ_logits"]]
        selectors = [CandidateSelector(o, self.bev, self.vehicle, self.selection_config) for o in occ]
        if self.beam is not None:
            out = self.beam.decode(bev, target, selectors, scene=scene)
            if self.selection == "score":
                out = [sorted(c, key=lambda x: -x.score) for c in out]
            return [[c for c in cands if c.path.segments] for cands in out], occ, selectors
        gen = self.model.generate(bev, target, top_k=self.top_k, scene=scene)
        tgt = target.double().cpu().numpy()
        result = []
        for b, sel in enumerate(selectors):
            cands = [c for c in rollout_paths(gen, b) if c.path.segments]
            if self.selection == "safety" and len(cands) > 1:
                order, _ = sel.rank(cands, tgt[b])
                cands = [cands[i] for i in order]
            result.append(cands)
        return result, occ, selectors

    def plan_observations(self, observations: list[CameraObservation]) -> list[Plan]:
        """Plans (world frame) in one batched network call; ``time_ms`` is the batch time per observation."""
        t0 = time.perf_counter()
        plans: list[Plan | None] = [None] * len(observations)
        todo = []
        for i, obs in enumerate(observations):
            why = self.refusal(obs)
            if why is None:
                todo.append(i)
            else:
                plans[i] = Plan(scene_id=obs.scene_id, ok=False, error=why)
        if todo:
            cands_all, _, selectors = self.ranked([self.inputs(observations[i]) for i in todo])
            for i, cands, sel in zip(todo, cands_all, selectors):
                obs = observations[i]
                why = unsafe_refusal(cands[:self.max_candidates], sel, self.selection)
                cands = [_to_world(np.asarray(obs.start, dtype=float), c) for c in cands[:self.max_candidates]]
                plans[i] = (Plan(scene_id=obs.scene_id, ok=True, path=cands[0].path, candidates=cands[1:])
                            if cands and why is None else
                            Plan(scene_id=obs.scene_id, ok=False, error=why or "the model predicted no segment"))
        dt = (time.perf_counter() - t0) * 1000.0 / max(len(observations), 1)
        for p in plans:
            p.time_ms = dt
        return plans

    def plan_observation(self, obs: CameraObservation) -> Plan:
        """One observation (batch 1)."""
        return self.plan_observations([obs])[0]


class CameraPipeline:
    """Sensor + camera planner: the :class:`~multipark.planner.base.Planner` interface in camera mode.

    ``plan(scene)`` renders the scene's observation (:class:`CameraSensor`) and hands only that
    to the :class:`CameraPlanner`; ``time_ms`` is the planner's time (rendering excluded: a car's
    cameras deliver images for free).
    """

    def __init__(self, planner: CameraPlanner, sensor: CameraSensor | None = None):
        self.planner = planner
        self.sensor = sensor if sensor is not None else CameraSensor(planner.model_config.camera_rig)
        self.name = planner.name
        self.decoding = planner.decoding
        self.top_k = planner.top_k
        self.selection = planner.selection
        self.vehicle = planner.vehicle

    def vehicle_problem(self, scene: Scene) -> str | None:
        """Why ``scene``'s vehicle is not the one the network was trained for, or ``None``."""
        return vehicle_mismatch(scene.vehicle, self.vehicle)

    def plan_many(self, scenes: list[Scene]) -> list[Plan]:
        return self.planner.plan_observations([self.sensor.observe(s) for s in scenes])

    def plan(self, scene: Scene) -> Plan:
        return self.plan_many([scene])[0]
