"""``multipark plan``: plan scenes with a learned planner (default: the shipped MultiPark checkpoint)."""

from __future__ import annotations

import sys

from multipark.cli.args import int_within, positive_int
from multipark.io.atomic import check_writable
from multipark.io.errors import InputError
from multipark.planner.beam import BeamConfig, BeamError
from multipark.planner.camera_planner import CAMERA_OCC_THRESHOLD
from multipark.planner.learned import BEAM_TOP_K, MAX_TOP_K, ROLLOUT_TOP_K
from multipark.planner.selection import SELECTIONS, SelectionConfig

METHODS = ("multipark", "goalstatus", "onlyreg", "parkinge2e", "parkingmlp", "transfuser",
           "transparking")  # = multipark.model.config.METHODS
MAX_BEAM_WIDTH = 256  # chains per scene: more only costs time
MAX_BEAM_SEGMENTS = 64  # segments per chain: far past any parking manoeuvre


def add_parser(sub) -> None:
    p = sub.add_parser("plan", help="plan scenes with MultiPark or a baseline (the shipped MultiPark by default)",
                       description="Rasterise each scene from its start pose, decode candidate paths with the "
                                   "model and write plan JSON v1 in world coordinates: the selected path and the "
                                   "candidates, with the planning time per scene (batch 1, one thread). A scene "
                                   "for another vehicle than the checkpoint's is refused; a start that leaves the "
                                   "scene bounds or overlaps occupied cells gets ok: false.")
    p.add_argument("scenes", help="scene file (.json)")
    p.add_argument("--out", required=True, help="plan file to write (.json)")
    add_learned_options(p)
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(run=run)


def add_learned_options(p) -> None:
    """The options that build a learned planner (``plan``, ``drive``): checkpoint, decoding, selection, inputs."""
    p.add_argument("--checkpoint", help="checkpoint or exported weights; 'default' / 'camera': the shipped raster / camera-mode checkpoint (default: default)")
    p.add_argument("--method", choices=METHODS,
                   help="planner the checkpoint must hold (default: whatever it holds, see its model config)")
    p.add_argument("--top-k", type=int_within(1, MAX_TOP_K), default=None,
                   help="first-segment branches per gear; 2·K candidates per scene with the rollout (default: "
                        f"{BEAM_TOP_K} with the beam, {ROLLOUT_TOP_K} with the rollout: every query of a gear of "
                        "the shipped model, at most a model's queries)")
    p.add_argument("--selection", choices=SELECTIONS, default="safety",
                   help="how the path is chosen among the candidates: 'safety' ranks them on the OCC raster "
                        "the network saw (safe, then ending at the target, then a cell clear, then score); 'score' "
                        "takes the network's best-scoring chain (default: safety)")
    p.add_argument("--clear-first", action="store_true",
                   help="with --selection safety: rank (and prune the beam) by a one-cell margin before anything "
                        "else, so a path kept a cell away from every occupied cell beats one that parks closer "
                        "(fewer avoidable grazes, fewer parked scenes; docs/benchmarks/selection.md)")
    p.add_argument("--keep-unsafe", action="store_true",
                   help="with --selection safety: return the best path even when every candidate fails the safe "
                        "test on the planner's raster (default: give up on that scene, ok: false)")
    p.add_argument("--decoding", choices=("auto", "beam", "rollout"), default="auto",
                   help="how candidates are decoded: 'beam' tries several queries at every segment and keeps "
                        "the chains that stay clear of the OCC raster (MultiPark-type models only); 'rollout' is "
                        "the paper's argmax rollout; 'auto' is beam where the model supports it (default: auto)")
    p.add_argument("--beam-width", type=int_within(1, MAX_BEAM_WIDTH), default=BeamConfig.width,
                   help=f"beam decoding: chains kept per scene after each segment (default: {BeamConfig.width})")
    p.add_argument("--beam-branch", type=int_within(1, MAX_TOP_K), default=BeamConfig.branch,
                   help=f"beam decoding: queries a chain may continue with (default: {BeamConfig.branch})")
    p.add_argument("--beam-segments", type=int_within(1, MAX_BEAM_SEGMENTS), default=BeamConfig.max_segments,
                   help="beam decoding: most segments per chain, possibly more than the model was trained with "
                        f"(default: {BeamConfig.max_segments})")
    p.add_argument("--beam-retry", type=beam_sizes, default=_default_retry(),
                   help="beam decoding: WIDTHxBRANCHxSEGMENTS of the wider second search for the scenes the first "
                        "leaves without a safe, clear path to the target, or 'none' (default: "
                        f"{_default_retry()})")
    p.add_argument("--perception-errors", nargs="?", const="perception_errors", metavar="CONFIG",
                   help="raster mode: corrupt the rasters the planner sees as a perception stack would "
                        "(dropped and shifted obstacles, jittered slots, missing markings; a noise config, "
                        "default multipark/configs/perception_errors.yaml); the scoring stays exact")
    p.add_argument("--perception-seed", type=int, default=0, help="seed of the perception errors (default: 0)")
    p.add_argument("--camera-seed", type=int, default=0,
                   help="camera-mode checkpoints: seed of the rendered images' look (default: 0)")
    p.add_argument("--occ-threshold", type=float, default=None, metavar="P",
                   help="camera-mode checkpoints: the probability from which a cell of the network's own OCC head "
                        f"counts as occupied for the beam and the selection (default: {CAMERA_OCC_THRESHOLD})")
    p.add_argument("--threads", type=positive_int, default=1, help="torch threads (default: 1)")
    p.add_argument("--runtime", choices=("torch", "onnx"), default="torch",
                   help="what runs the network: 'torch', or 'onnx': its ONNX export on ONNX Runtime with --threads "
                        "intra-op threads (exported on first use into a cache folder; --checkpoint may also be a "
                        "folder written by multipark export; needs pip install multipark[onnx]) (default: torch)")


def _default_retry() -> str:
    return "none" if BeamConfig.retry_width is None else \
        f"{BeamConfig.retry_width}x{BeamConfig.retry_branch}x{BeamConfig.retry_segments}"


def beam_sizes(text: str) -> tuple[int, int, int] | None:
    """``WIDTHxBRANCHxSEGMENTS`` (each within the CLI's limits) → a tuple, or ``None`` for ``none``."""
    import argparse

    if text.strip().lower() == "none":
        return None
    parts = text.lower().split("x")
    try:
        w, b, n = (int(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxBRANCHxSEGMENTS such as 48x6x16, or none; got {text!r}") \
            from None
    for name, v, hi in (("width", w, MAX_BEAM_WIDTH), ("branch", b, MAX_TOP_K), ("segments", n, MAX_BEAM_SEGMENTS)):
        if not 1 <= v <= hi:
            raise argparse.ArgumentTypeError(f"retry {name} must be within 1..{hi}, got {v}")
    return w, b, n


def learned_planner_from_args(args, scenes: list, scenes_file: str) -> tuple[object, dict]:
    """The learned planner :func:`add_learned_options` describes, checked against the scenes' vehicles, and
    its settings for the output file.

    Raises:
        InputError: no such or no usable checkpoint, options it does not support, another vehicle.
    """
    import torch

    from multipark.planner.factory import learned_planner
    from multipark.planner.learned import DEFAULT_CHECKPOINT
    from multipark.training.perception_noise import load_noise_config

    torch.set_num_threads(args.threads)
    ckpt = args.checkpoint or DEFAULT_CHECKPOINT
    retry = getattr(args, "beam_retry", beam_sizes(_default_retry()))
    beam = BeamConfig(width=args.beam_width, branch=args.beam_branch, max_segments=args.beam_segments,
                      retry_width=retry[0] if retry else None, **({"retry_branch": retry[1],
                                                                  "retry_segments": retry[2]} if retry else {}))
    errors = load_noise_config(args.perception_errors) if args.perception_errors else None
    runtime = getattr(args, "runtime", "torch")
    selection_config = SelectionConfig(clear_first=args.clear_first, refuse_unsafe=not getattr(args, "keep_unsafe", False))
    try:  # InputError: not a usable checkpoint
        planner = learned_planner(ckpt, top_k=args.top_k, selection=args.selection, decoding=args.decoding,
                                  beam_config=beam, selection_config=selection_config,
                                  perception_errors=errors, perception_seed=args.perception_seed,
                                  camera_seed=args.camera_seed, runtime=runtime,
                                  occ_threshold=getattr(args, "occ_threshold", None))
    except FileNotFoundError:
        raise InputError("no such checkpoint", file=str(ckpt)) from None
    except BeamError as e:  # beam decoding of a model without segment queries, or beam sizes out of range
        raise InputError(f"{e}; use --decoding rollout", file=str(ckpt), field="--decoding") from None
    if args.method is not None and args.method != planner.name:
        raise InputError(f"the checkpoint holds a {planner.name} model, not {args.method}", file=str(ckpt))
    for s in scenes:
        why = planner.vehicle_problem(s)
        if why is not None:
            raise InputError(f"{why}; checkpoint {ckpt}", file=scenes_file, scene=s.id, field="vehicle")
    settings = {"checkpoint": str(ckpt), "top_k": planner.top_k, "selection": args.selection,
                "decoding": planner.decoding, **({"clear_first": True} if args.clear_first else {}),
                **({"keep_unsafe": True} if getattr(args, "keep_unsafe", False) else {}),
                **({"runtime": "onnx"} if runtime == "onnx" else {})}
    if errors is not None and errors.enabled:
        settings["perception_errors"] = {**errors.to_dict(), "seed": args.perception_seed}
    if hasattr(planner, "sensor"):  # camera mode: the images' rig and look
        settings["camera"] = {"rig": str(planner.planner.model_config.camera_rig), "seed": args.camera_seed,
                              "occ_threshold": planner.planner.occ_threshold}
    if planner.decoding == "beam":
        settings["beam"] = {"width": beam.width, "branch": beam.branch, "max_segments": beam.max_segments,
                            "retry": None if beam.retry_width is None else
                            {"width": beam.retry_width, "branch": beam.retry_branch,
                             "max_segments": beam.retry_segments}}
    return planner, settings


def run(args) -> int:
    from multipark.io.plan_io import write_plans
    from multipark.io.scene_io import read_scenes
    from multipark.plan import PlanFile
    from multipark.planner.run import plan_scenes

    check_writable(args.out)
    scenes = read_scenes(args.scenes, require_scenes=True)
    planner, settings = learned_planner_from_args(args, scenes, args.scenes)
    plans = plan_scenes(planner, scenes, progress=not args.no_progress, desc="plan")
    write_plans(args.out, PlanFile(planner=planner.name, plans=plans, extra=settings))
    sys.stdout.write(f"planned {sum(p.ok for p in plans)}/{len(plans)} scenes; wrote {args.out}\n")
    return 0
