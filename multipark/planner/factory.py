"""The learned planner a checkpoint asks for: raster mode or camera mode (``model.input_mode``).

Checkpoints are named by path or by the shipped names of :func:`resolve_checkpoint`: ``default``
(the raster checkpoint, :data:`~multipark.planner.learned.DEFAULT_CHECKPOINT`) and ``camera``
(the camera-mode checkpoint, :data:`CAMERA_CHECKPOINT`).
"""

from __future__ import annotations

from pathlib import Path

from multipark.io.errors import InputError
from multipark.io.torch_file import read_torch_file
from multipark.planner.beam import BeamConfig
from multipark.planner.learned import DEFAULT_CHECKPOINT, LearnedPlanner
from multipark.planner.selection import SelectionConfig
from multipark.training.perception_noise import NoiseConfig

CAMERA_CHECKPOINT = DEFAULT_CHECKPOINT.parent / "multipark_camera.pt"  # the shipped camera-mode checkpoint
CAMERA_TRAIN_COMMAND = ("multipark train --config multipark_camera --out runs/multipark_camera "
                        "--export multipark/assets/multipark_camera.pt")
SHIPPED_CHECKPOINTS = {"default": DEFAULT_CHECKPOINT, "camera": CAMERA_CHECKPOINT}  # names -> files


def resolve_checkpoint(name_or_path: str | Path | None = None) -> Path:
    """The checkpoint file a ``--checkpoint`` value means.

    ``None`` is the shipped raster checkpoint; ``"default"`` and ``"camera"`` name the shipped
    raster and camera-mode checkpoints (:data:`SHIPPED_CHECKPOINTS`) unless a file of that name
    exists (a file wins); anything else is a path, returned as given (loading it reports a missing file).

    Raises:
        InputError: ``"camera"`` or ``"default"`` is asked for and the shipped file is not installed.
    """
    if name_or_path is None:
        return DEFAULT_CHECKPOINT
    path = Path(name_or_path)
    name = str(name_or_path)
    if name in SHIPPED_CHECKPOINTS and not path.exists():
        shipped = SHIPPED_CHECKPOINTS[name]
        if not shipped.exists():
            how = f"train and export it: {CAMERA_TRAIN_COMMAND}" if name == "camera" else "reinstall multipark"
            raise InputError(f"the shipped {name!r} checkpoint is not installed; {how}", file=str(shipped))
        return shipped
    return path


def checkpoint_input_mode(path: str | Path) -> str:
    """``"raster"`` or ``"camera"``: the input mode of a checkpoint's model config.

    Raises:
        FileNotFoundError: no such file. InputError: not a MultiPark checkpoint.
    """
    state = read_torch_file(path, map_location="cpu")
    config = state.get("config") if isinstance(state, dict) else None
    if not isinstance(config, dict) or not isinstance(config.get("model"), dict):
        raise InputError("not a MultiPark checkpoint (no model weights and model config)", file=str(path))
    return str(config["model"].get("input_mode", "raster"))


def _input_mode(path: Path) -> str:
    """:func:`checkpoint_input_mode`, also of an ONNX export folder (its manifest's model config)."""
    if path.is_dir() and (path / "manifest.json").is_file():
        from multipark.export.ort_model import read_manifest

        return str(read_manifest(path).get("model", {}).get("input_mode", "raster"))
    return checkpoint_input_mode(path)


def learned_planner(checkpoint: str | Path | None = None, *, top_k: int | None = None, selection: str = "safety",
                    decoding: str = "auto", beam_config: BeamConfig = BeamConfig(),
                    selection_config: SelectionConfig = SelectionConfig(), perception_errors: NoiseConfig | None = None,
                    perception_seed: int = 0, camera_seed: int = 0, device: str = "cpu", runtime: str = "torch",
                    max_candidates: int | None = None, occ_threshold: float | None = None):
    """A :class:`LearnedPlanner` for a raster checkpoint, a :class:`~multipark.planner.camera_planner.CameraPipeline`
    (a camera sensor seeded by ``camera_seed`` in front of a camera planner) for a camera-mode one.

    ``checkpoint`` is a path or a shipped name (:func:`resolve_checkpoint`: ``default``, ``camera``).
    ``runtime`` is ``"torch"`` or ``"onnx"`` (the checkpoint's ONNX export on ONNX Runtime, exported
    on first use: :class:`LearnedPlanner`); with ``"onnx"``, ``checkpoint`` may also be an export folder.
    ``top_k``: first-segment branches per gear (``None``: the decoding's default,
    :func:`~multipark.planner.learned.default_top_k`). ``max_candidates`` keeps at most that many candidates
    per scene, the selected path first (``None``: all).
    ``occ_threshold`` (camera mode only) is the probability from which a cell of the network's OCC head
    counts as occupied for the beam and the selection (``None``: the camera planner's default,
    :data:`~multipark.planner.camera_planner.CAMERA_OCC_THRESHOLD`).

    Raises:
        FileNotFoundError: no such checkpoint file.
        InputError: a shipped name whose file is not installed; perception errors asked of a
            camera-mode checkpoint (they corrupt rasters; a camera planner's errors are its own); an OCC
            threshold asked of a raster checkpoint, or one outside (0, 1].
    """
    path = resolve_checkpoint(checkpoint)
    opts = dict(top_k=top_k, selection=selection, decoding=decoding, beam_config=beam_config,
                selection_config=selection_config, device=device, runtime=runtime, max_candidates=max_candidates)
    if _input_mode(path) == "camera":
        from multipark.planner.camera_planner import CameraPipeline, CameraPlanner
        from multipark.planner.camera_sensor import CameraSensor

        if perception_errors is not None and perception_errors.enabled:
            raise InputError("perception errors corrupt rasters; a camera-mode checkpoint perceives from images",
                             file=str(path), field="--perception-errors")
        if occ_threshold is not None:
            opts["occ_threshold"] = occ_threshold
        planner = CameraPlanner(path, **opts)
        return CameraPipeline(planner, CameraSensor(planner.model_config.camera_rig, seed=camera_seed))
    if occ_threshold is not None:
        raise InputError("an OCC threshold applies to a camera-mode checkpoint's own OCC head; this one reads "
                         "its OCC raster as input", file=str(path), field="--occ-threshold")
    return LearnedPlanner(path, perception_errors=perception_errors, perception_seed=perception_seed, **opts)
