"""The learned planner: scene → BEV features from its start → model rollout → plan in the world frame."""

from __future__ import annotations

import time
import warnings
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from multipark.bev.raster import BEVExtentWarning
from multipark.checks.pose_in_scene import pose_problem
from multipark.data.features import bev_config_of, build_features
from multipark.geometry.se2 import compose
from multipark.io.errors import InputError
from multipark.model.load import load_model
from multipark.plan import Candidate, Plan, Segment
from multipark.plan import Path as PlanPath
from multipark.planner.beam import BeamConfig, BeamDecoder, supports_beam
from multipark.planner.selection import OCC_THRESHOLD, SELECTIONS, CandidateSelector, SelectionConfig, unsafe_refusal
from multipark.planner.start_check import start_overlaps, vehicle_mismatch
from multipark.scenes.model import Scene
from multipark.training.perception_noise import NoiseConfig, PerceptionNoise

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent.parent / "assets" / "multipark_default.pt"
DECODINGS = ("auto", "beam", "rollout")
RUNTIMES = ("torch", "onnx")  # what runs the network: torch, or its ONNX export on ONNX Runtime
MAX_TOP_K = 64  # first-segment branches per gear: more than any model has queries
# The default first-segment branches per gear, by decoding. Both take every non-padding query of the default
# model (3 x 5 per gear, the paper's "parallel decoding multimodalities"), each chosen on the tuning sets of
# seeds 2024 and 3030 against 4 and 8: the rollout parks more complex and extreme scenes
# (docs/benchmarks/rollout_top_k.md), the beam more extreme parallel slots (docs/benchmarks/beam_top_k.md).
BEAM_TOP_K = 15
ROLLOUT_TOP_K = 15


def default_top_k(decoding: str, queries: int) -> int:
    """The planner's first-segment branches per gear for a resolved ``decoding`` (``"beam"`` or ``"rollout"``),
    at most a gear's ``queries`` (its non-padding queries: ``ModelConfig.pad_index``)."""
    return max(1, min(BEAM_TOP_K if decoding == "beam" else ROLLOUT_TOP_K, queries))


def decoder_setup(model: torch.nn.Module, queries: int, decoding: str, top_k: int | None,
                  beam_config: BeamConfig) -> tuple[str, int, BeamDecoder | None]:
    """``(decoding, top_k, beam)`` as a planner uses them: ``"auto"`` resolved (beam where ``model`` supports
    it, else the rollout), ``top_k`` ``None`` resolved to the decoding's default within a gear's ``queries``,
    and the beam decoder (``None`` for the rollout) with that ``top_k`` as its ``first_branch``."""
    if decoding == "auto":
        decoding = "beam" if supports_beam(model) else "rollout"
    top_k = default_top_k(decoding, queries) if top_k is None else top_k
    beam = BeamDecoder(model, replace(beam_config, first_branch=top_k)) if decoding == "beam" else None
    return decoding, top_k, beam


def check_planner_options(top_k: int | None, selection: str, decoding: str, max_candidates: int | None = None) -> None:
    """Raises ValueError for a learned planner's options out of range (shared by both input modes)."""
    if top_k is not None and not 1 <= top_k <= MAX_TOP_K:
        raise ValueError(f"top_k must be within 1..{MAX_TOP_K} (the queries of a gear), got {top_k}")
    if max_candidates is not None and max_candidates < 1:
        raise ValueError(f"max_candidates must be at least 1 (or None: all), got {max_candidates}")
    if selection not in SELECTIONS:
        raise ValueError(f"selection must be one of {SELECTIONS}, got {selection!r}")
    if decoding not in DECODINGS:
        raise ValueError(f"decoding must be one of {DECODINGS}, got {decoding!r}")


def load_runtime_model(path: Path, device: str, runtime: str = "torch"):
    """The network of a checkpoint for ``runtime`` (``"torch"`` or ``"onnx"``; see :class:`LearnedPlanner`)."""
    if runtime not in RUNTIMES:
        raise ValueError(f"runtime must be one of {RUNTIMES}, got {runtime!r}")
    if runtime == "onnx":
        from multipark.export.ort_model import load_onnx_for

        return load_onnx_for(path, threads=torch.get_num_threads())
    return load_model(path, device=device)


def _to_world(start: np.ndarray, cand: Candidate) -> Candidate:
    segs = [Segment(s.gear, compose(start, s.poses)) for s in cand.path.segments]
    if segs:
        segs[0].poses[0] = start  # exact start pose
    return Candidate(score=cand.score, path=PlanPath(segs))


class LearnedPlanner:
    """MultiPark (or a baseline of multipark.model.baselines: whatever the checkpoint holds) from a checkpoint.

    The plan's ``path`` is the candidate chosen by ``selection``:

    - ``"safety"`` (default; the paper's onboard step): candidates ranked by
      :class:`~multipark.planner.selection.CandidateSelector` on the OCC raster the network saw —
      safe (the footprint, at every pose of the path densified to 0.1 m, touches no occupied
      cell), then those that end at the target, then clear (the footprint grown by one cell
      touches none), then the endpoint miss, then the model's score (``clear_first`` in the
      selection config puts clear before everything);
    - ``"score"``: the network's own order (its highest-scoring chain), nothing checked.

    The other candidates follow in the same order (at most ``max_candidates`` in all, when given).

    What the selection (and the beam) tests against is what the network reads: the OCC raster of
    its input; for a network trained without it (``model.use_occ: false``: GoalStatus, the "w/o OCC"
    ablations) the raster is never read after rasterising (the network sees it zeroed), and the
    selection tests the network's *own* OCC head instead (thresholded at
    :data:`~multipark.planner.selection.OCC_THRESHOLD`; the camera planner thresholds its head at its
    own default, chosen for the shipped camera checkpoint). That head is a function
    of the inputs the network was shown (PSD and target), supervised in training with the OCC
    labels as every method's is (``loss.w_occ``), so the method selects on its own perception and
    on nothing it was not shown; the start check against occupied cells (below) is skipped for it,
    as in camera mode (a false positive of the head would block every plan).

    The candidates come from ``decoding``:

    - ``"rollout"``: the paper's next-segment rollout (:meth:`MultiPark.generate`): ``top_k``
      first-segment branches per gear, argmax afterwards (``2·top_k`` candidates);
    - ``"beam"``: safety-guided beam decoding (:mod:`multipark.planner.beam`), which tries several
      queries at every segment and keeps the chains that stay clear of the OCC raster; only for
      segment-query models (MultiPark, GoalStatus, the ablations). Its candidates are always
      ranked by safety unless ``selection="score"``;
    - ``"auto"`` (default): beam where the model supports it, else the rollout.

    Args:
        checkpoint: a training checkpoint or an exported weights file; ``None`` = the shipped default.
        top_k: first-segment branches per gear (``2·top_k`` candidates per scene); with beam
            decoding, the beam's ``first_branch``. ``None``: the decoding's default
            (:func:`default_top_k`: 15 for either decoding, at most the model's queries per gear).
        device: torch device.
        selection: ``"safety"`` or ``"score"``.
        selection_config: thresholds of the safety ranking.
        decoding: ``"auto"``, ``"beam"`` or ``"rollout"``.
        beam_config: the beam's sizes (its ``first_branch`` is replaced by ``top_k``).
        runtime: ``"torch"`` (default) runs the checkpoint's network in torch; ``"onnx"`` runs its
            ONNX export on ONNX Runtime (:mod:`multipark.export.ort_model`; exported on first use
            into a cache folder, or ``checkpoint`` may name an export folder), with as many
            intra-op threads as torch has (``torch.get_num_threads()``).
        max_candidates: keep at most this many candidates per scene, the selected path first
            (``None``: all); Table II times every method at one candidate this way.
        perception_errors: test-time perception errors on the rasters (dropped and shifted
            obstacles, jittered slots, missing markings: :class:`~multipark.training.perception_noise.NoiseConfig`,
            e.g. ``multipark/configs/perception_errors.yaml``), drawn per scene from
            ``perception_seed`` and the scene id; everything downstream of the network (beam,
            selection, the start check) then sees the corrupted rasters, as a car would see its
            perception stack's output. ``None``: the exact rasters.

    Raster mode is the planner of a BEV input from a perception stack; camera-mode checkpoints
    plan from images through :class:`~multipark.planner.camera_planner.CameraPlanner` instead.
    """

    def __init__(self, checkpoint: str | Path | None = None, top_k: int | None = None, device: str = "cpu",
                 selection: str = "safety", selection_config: SelectionConfig = SelectionConfig(),
                 decoding: str = "auto", beam_config: BeamConfig = BeamConfig(),
                 perception_errors: NoiseConfig | None = None, perception_seed: int = 0, runtime: str = "torch",
                 max_candidates: int | None = None):
        check_planner_options(top_k, selection, decoding, max_candidates)
        path = Path(checkpoint) if checkpoint is not None else DEFAULT_CHECKPOINT
        loaded = load_runtime_model(path, device, runtime)
        if loaded.config.input_mode == "camera":
            raise InputError("a camera-mode checkpoint plans from images (multipark.planner.camera_planner), "
                             "not from rasters", file=str(path))
        self.model = loaded.model
        self.runtime = runtime
        self.model_config = loaded.config
        self.vehicle = loaded.vehicle  # the car the network was trained for; other cars are refused
        self.name = loaded.config.method
        self.checkpoint = path
        self.max_candidates = max_candidates
        # the occupancy the selection and the beam test (class docstring): the input raster, or the OCC head
        self.occ_source = "input" if loaded.config.use_occ else "head"
        self.device = torch.device(device)
        self.bev = bev_config_of(loaded.config)
        self.selection = selection
        self.selection_config = selection_config
        # as used: "beam" or "rollout", the branches per gear, the beam decoder or None
        self.decoding, self.top_k, self.beam = decoder_setup(self.model, loaded.config.pad_index, decoding, top_k,
                                                             beam_config)
        self.perception_errors = perception_errors if perception_errors is not None and perception_errors.enabled else None
        self.perception_seed = perception_seed

    def features(self, scene: Scene) -> dict[str, torch.Tensor]:
        """The network inputs of one scene from its start: ``bev`` ``(1, 3, H, W)``, ``target_pose`` ``(1, 3)``."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BEVExtentWarning)
            f = build_features(scene, None, self.bev, max_points=1)
        out = {k: torch.from_numpy(f[k]).unsqueeze(0).to(self.device) for k in ("bev", "target_pose")}
        if self.perception_errors is not None:
            seed = np.random.SeedSequence([self.perception_seed, zlib.crc32(scene.id.encode())]).generate_state(1)
            gen = torch.Generator().manual_seed(int(seed[0]))
            out = PerceptionNoise(self.perception_errors)(out, gen)
        return out

    def selection_occ(self, feats: dict[str, torch.Tensor], occ_logits: torch.Tensor | None = None) -> np.ndarray:
        """The ``(H, W)`` occupancy (values > 0.5 occupied) that one scene's candidates are tested against.

        Args:
            feats: the scene's :meth:`features`.
            occ_logits: ``(H, W)`` the network's OCC head on them; needed, and only read, when
                ``occ_source`` is ``"head"`` (a network without OCC input: class docstring).
        """
        if self.occ_source == "input":
            return feats["bev"][0, 0].cpu().numpy()
        if occ_logits is None:
            raise ValueError("a network without OCC input selects on its own OCC head: occ_logits are needed")
        return (torch.sigmoid(occ_logits.float()) >= OCC_THRESHOLD).float().cpu().numpy()

    def _selector(self, feats: dict[str, torch.Tensor], occ_logits: torch.Tensor | None = None) -> CandidateSelector:
        """The safety ranking of one scene on :meth:`selection_occ`."""
        return CandidateSelector(self.selection_occ(feats, occ_logits), self.bev, self.vehicle, self.selection_config)

    def candidates(self, feats: list[dict[str, torch.Tensor]]) -> list[list[Candidate]]:
        """Per scene, its non-empty candidates in the ego frame of its start, best first."""
        return self.ranked(feats)[0]

    @torch.no_grad()
    def ranked(self, feats: list[dict[str, torch.Tensor]]) -> tuple[list[list[Candidate]],
                                                                    list[CandidateSelector | None]]:
        """:meth:`candidates`, and each scene's selector (the raster its candidates were tested on;
        ``None`` for the rollout with the score selection, which tests nothing)."""
        from multipark.model.paths import rollout_paths

        bev = torch.cat([f["bev"] for f in feats])
        target = torch.cat([f["target_pose"] for f in feats])
        scene = self.model.encode(bev, target) if self.occ_source == "head" else None  # its OCC head, then decoding
        heads = [None] * len(feats) if scene is None else list(scene["occ_logits"])
        # the beam tests every segment; the rollout's candidates are only tested to rank them (safety selection)
        needed = self.beam is not None or self.selection == "safety"
        selectors = [self._selector(f, h) if needed else None for f, h in zip(feats, heads)]
        if self.beam is not None:
            out = self.beam.decode(bev, target, selectors, scene=scene)
            if self.selection == "score":
                out = [sorted(c, key=lambda x: -x.score) for c in out]
            return [[c for c in cands if c.path.segments] for cands in out], selectors
        out = self.model.generate(bev, target, top_k=self.top_k, scene=scene)
        result = []
        for b, sel in enumerate(selectors):
            cands = [c for c in rollout_paths(out, b) if c.path.segments]
            if self.selection == "safety" and len(cands) > 1:
                order, _ = sel.rank(cands, target[b].double().cpu().numpy())
                cands = [cands[i] for i in order]
            result.append(cands)
        return result, selectors

    def vehicle_problem(self, scene: Scene) -> str | None:
        """Why ``scene``'s vehicle is not the one the network was trained for, or ``None``."""
        return vehicle_mismatch(scene.vehicle, self.vehicle)

    def refusal(self, scene: Scene) -> str | None:
        """Why this planner does not plan ``scene`` at all, or ``None``.

        The scene's vehicle must be the one the network was trained for; the start must be a
        finite pose whose footprint lies inside the scene's bounds (:func:`~multipark.checks.pose_problem`).
        :meth:`plan_many` also refuses a start that overlaps an occupied cell of the OCC raster
        the network sees (the car's own perception, not the scene's polygons); a network without
        OCC input sees none, so its starts are not tested (class docstring).
        """
        return self.vehicle_problem(scene) or pose_problem(scene.start, scene.bounds, self.vehicle, "start")

    def plan_many(self, scenes: list[Scene]) -> list[Plan]:
        """Plans for ``scenes`` in one batched decoding; ``time_ms`` is the batch time per scene."""
        t0 = time.perf_counter()
        plans: list[Plan | None] = [None] * len(scenes)
        todo, feats = [], []
        for i, scene in enumerate(scenes):
            why = self.refusal(scene)
            if why is None:
                f = self.features(scene)
                if self.occ_source == "input" and start_overlaps(f["bev"][0, 0].cpu().numpy(), self.bev, self.vehicle):
                    why = "the start footprint overlaps occupied cells of the occupancy raster"
                else:
                    todo.append(i)
                    feats.append(f)
            if why is not None:
                plans[i] = Plan(scene_id=scene.id, ok=False, error=why)
        ranked, selectors = self.ranked(feats) if feats else ([], [])
        for i, cands, sel in zip(todo, ranked, selectors):
            scene = scenes[i]
            why = unsafe_refusal(cands[:self.max_candidates], sel, self.selection)
            cands = [_to_world(np.asarray(scene.start, dtype=float), c) for c in cands[:self.max_candidates]]
            if not cands or why is not None:
                plans[i] = Plan(scene_id=scene.id, ok=False, error=why or "the model predicted no segment")
                continue
            plans[i] = Plan(scene_id=scene.id, ok=True, path=cands[0].path, candidates=cands[1:])
        dt = (time.perf_counter() - t0) * 1000.0 / max(len(scenes), 1)
        for p in plans:
            p.time_ms = dt
        return [p for p in plans if p is not None]

    def plan(self, scene: Scene) -> Plan:
        """One scene (batch 1); ``time_ms`` covers rasterising, the network and path conversion."""
        return self.plan_many([scene])[0]
