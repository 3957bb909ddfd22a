"""``export_onnx``: a checkpoint -> ONNX graphs and a manifest in one folder.

Files written to ``out_dir``:

- ``encoder.onnx``: :class:`~multipark.export.graphs.EncoderGraph` (rasters, target pose; camera
  mode: images -> scene tokens, OCC / PSD logits and, for MultiPark, every decoder layer's
  cross-attention keys and values);
- ``decoder_step.onnx`` (MultiPark and its variants: GoalStatus, the ablations, OnlyReg):
  :class:`~multipark.export.graphs.DecoderStepGraph`, one segment step for ``(B, S)`` chains;
- ``token_step.onnx`` (ParkingE2E): :class:`~multipark.export.graphs.TokenStepGraph`;
- ``stream_step.onnx`` (TransParking): :class:`~multipark.export.graphs.StreamStepGraph`;
- ``manifest.json``: format version, opset, the torch / onnx versions, the checkpoint's SHA-256,
  the model config, the vehicle, the rig (camera mode), each graph's input / output names,
  shapes (symbolic names for the dynamic axes) and dtypes.

Batch (``batch``) and chain (``chains``) axes are dynamic; the raster and image sizes are the
config's. The export uses torch's TorchScript-based exporter (``dynamo=False``), which needs only
the ``onnx`` package. Each graph is checked with ``onnx.checker`` after writing. The files are
written to a temporary folder beside ``out_dir`` and moved in, the manifest last, so a folder
with a manifest always holds a complete export.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import warnings
from pathlib import Path

import torch

from multipark.io.errors import InputError
from multipark.model.load import LoadedModel, load_model

FORMAT_VERSION = 1
DEFAULT_OPSET = 17
EXPORTABLE_KINDS = ("multipark", "onlyreg", "parkinge2e", "transparking")  # ModelConfig.kind values with graphs here
ONNX_HINT = "pip install multipark[onnx]"


def require_onnx() -> None:
    """Raises InputError (one line, with the install hint) when the onnx package is missing."""
    try:
        import onnx  # noqa: F401
    except ImportError:
        raise InputError(f"the onnx package is not installed: {ONNX_HINT}") from None


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _spec(name: str, shape: list, dtype: str) -> dict:
    return {"name": name, "shape": shape, "dtype": dtype}


def _graph_specs(loaded: LoadedModel) -> dict[str, dict]:
    """Input / output specs of each graph of a model (manifest entries)."""
    cfg = loaded.config
    h, w, d = cfg.bev_height, cfg.bev_width, cfg.d_model
    gh, gw = cfg.token_grid()
    tokens = gh * gw + 1
    enc_in = [_spec("bev", ["batch", 3, h, w], "float32"), _spec("target_pose", ["batch", 3], "float32")]
    if cfg.camera_mode:
        cams = loaded.model.encoder.camera
        enc_in.append(_spec("images", ["batch", len(cams.camera_names), 3, *cams.image_shape], "float32"))
    enc_out = [_spec("memory", ["batch", tokens, d], "float32"), _spec("memory_pos", ["batch", tokens, d], "float32"),
               _spec("occ_logits", ["batch", h, w], "float32"), _spec("psd_logits", ["batch", h, w], "float32")]
    if cfg.kind == "transparking":
        vocab = loaded.model.tokenizer.vocab
        return {"encoder": {"file": "encoder.onnx", "inputs": enc_in, "outputs": enc_out},
                "stream_step": {"file": "stream_step.onnx",
                                "inputs": [_spec("x_tokens", ["batch", "length"], "int64"),
                                           _spec("y_tokens", ["batch", "length"], "int64"),
                                           _spec("memory", ["batch", tokens, d], "float32"),
                                           _spec("memory_pos", ["batch", tokens, d], "float32")],
                                "outputs": [_spec("x_logits", ["batch", vocab], "float32"),
                                            _spec("y_logits", ["batch", vocab], "float32")]}}
    if cfg.kind == "parkinge2e":
        vocab = loaded.model.tokenizer.vocab
        return {"encoder": {"file": "encoder.onnx", "inputs": enc_in, "outputs": enc_out},
                "token_step": {"file": "token_step.onnx",
                               "inputs": [_spec("tokens", ["batch", "length"], "int64"),
                                          _spec("memory", ["batch", tokens, d], "float32"),
                                          _spec("memory_pos", ["batch", tokens, d], "float32")],
                               "outputs": [_spec("logits", ["batch", vocab], "float32")]}}
    kv = ["batch", cfg.n_dec_layers, cfg.n_heads, tokens, d // cfg.n_heads]
    enc_out += [_spec("cross_k", kv, "float32"), _spec("cross_v", kv, "float32")]
    nq, npc = cfg.n_queries, cfg.n_pieces
    per_query = ["batch", "chains", 2, nq]
    dec_in = [_spec("starts", ["batch", "chains", 3], "float32"), _spec("target_pose", ["batch", 3], "float32"),
              _spec("cross_k", kv, "float32"), _spec("cross_v", kv, "float32")]
    dec_out = [_spec("logp", per_query, "float32"), _spec("score_logits", per_query, "float32"),
               _spec("valid_logits", per_query, "float32"), _spec("ds", per_query, "float32"),
               _spec("kappa", per_query + [npc], "float32"),
               _spec("waypoints", per_query + [npc + 1, 3], "float32")]
    return {"encoder": {"file": "encoder.onnx", "inputs": enc_in, "outputs": enc_out},
            "decoder_step": {"file": "decoder_step.onnx", "inputs": dec_in, "outputs": dec_out}}


def _dynamic_axes(specs: list[dict]) -> dict[str, dict[int, str]]:
    return {s["name"]: {i: a for i, a in enumerate(s["shape"]) if isinstance(a, str)} for s in specs}


def _export(module: torch.nn.Module, args: tuple, path: Path, graph: dict, opset: int) -> None:
    import onnx

    from multipark.export.graphs import constant_logspace

    with warnings.catch_warnings(), torch.no_grad(), constant_logspace():
        warnings.simplefilter("ignore")  # the tracer's notes on shapes it records as computed
        torch.onnx.export(module, args, str(path), input_names=[s["name"] for s in graph["inputs"]],
                          output_names=[s["name"] for s in graph["outputs"]], opset_version=opset,
                          dynamic_axes=_dynamic_axes(graph["inputs"] + graph["outputs"]), dynamo=False,
                          do_constant_folding=True)
    onnx.checker.check_model(str(path))


def _example_inputs(loaded: LoadedModel, batch: int = 2) -> dict[str, torch.Tensor]:
    cfg = loaded.config
    gen = torch.Generator().manual_seed(0)
    x = {"bev": (torch.rand(batch, 3, cfg.bev_height, cfg.bev_width, generator=gen) > 0.8).float(),
         "target_pose": torch.tensor([[6.0, -3.0, 1.5], [5.0, 2.0, -1.4]])[:batch]}
    if cfg.camera_mode:
        cams = loaded.model.encoder.camera
        x["images"] = torch.rand(batch, len(cams.camera_names), 3, *cams.image_shape, generator=gen)
    return x


def check_out_dir(out_dir: str | Path) -> Path:
    """``out_dir`` as a folder that can be written (created, with its parents, if missing).

    Raises:
        InputError: a file is in the way, or the folder (or the nearest existing parent) is not writable.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("is not a directory, cannot write an export there", file=str(out))
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"folder {str(probe)!r} is not writable", file=str(out))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create the folder ({e.strerror})", file=str(out)) from None
    return out


def export_loaded(loaded: LoadedModel, out_dir: str | Path, opset: int = DEFAULT_OPSET,
                  checkpoint: str | Path | None = None) -> dict:
    """Export a loaded network (:func:`export_onnx` without reading a file); returns the manifest."""
    require_onnx()
    import onnx

    from multipark.export.graphs import DecoderStepGraph, EncoderGraph, StreamStepGraph, TokenStepGraph

    cfg = loaded.config
    if cfg.kind not in EXPORTABLE_KINDS:
        raise InputError(f"ONNX export covers {', '.join(EXPORTABLE_KINDS)} models, not {cfg.kind}",
                         file=None if checkpoint is None else str(checkpoint))
    if opset < 17:
        raise ValueError(f"opset must be at least 17, got {opset}")
    out = check_out_dir(out_dir)
    graphs = _graph_specs(loaded)
    x = _example_inputs(loaded)
    enc_args = (x["bev"], x["target_pose"]) + ((x["images"],) if cfg.camera_mode else ())
    segment_queries = cfg.kind in ("multipark", "onlyreg")
    encoder = EncoderGraph(loaded.model, cross_kv=segment_queries)
    tmp = Path(tempfile.mkdtemp(prefix=".export-", dir=out))
    try:
        _export(encoder, enc_args, tmp / "encoder.onnx", graphs["encoder"], opset)
        with torch.no_grad():
            enc_out = encoder(*enc_args)
        if segment_queries:
            starts = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 0.5, 0.2], [-2.0, 1.0, -0.3]]]).expand(2, 3, 3).contiguous()
            _export(DecoderStepGraph(loaded.model), (starts, x["target_pose"], enc_out[4], enc_out[5]),
                    tmp / "decoder_step.onnx", graphs["decoder_step"], opset)
        elif cfg.kind == "parkinge2e":
            tokens = torch.tensor([[loaded.model.tokenizer.bos, 3, 5]] * 2)
            _export(TokenStepGraph(loaded.model), (tokens, enc_out[0], enc_out[1]), tmp / "token_step.onnx",
                    graphs["token_step"], opset)
        else:
            tokens = torch.tensor([[loaded.model.tokenizer.bos, 3, 5]] * 2)
            _export(StreamStepGraph(loaded.model), (tokens, tokens.flip(1), enc_out[0], enc_out[1]),
                    tmp / "stream_step.onnx", graphs["stream_step"], opset)
        manifest = {
            "format": "multipark-onnx", "version": FORMAT_VERSION, "opset": opset,
            "torch": torch.__version__, "onnx": onnx.__version__,
            "checkpoint": None if checkpoint is None else str(checkpoint),
            "checkpoint_sha256": None if checkpoint is None else file_sha256(checkpoint),
            "kind": cfg.kind, "method": cfg.method, "step": loaded.step,
            "encoder_precision": "float32", "model": cfg.to_dict(), "vehicle": loaded.vehicle.to_dict(),
            "graphs": graphs,
        }
        if cfg.camera_mode:
            from multipark.camera.rig import load_rig

            cams = loaded.model.encoder.camera
            manifest["rig"] = load_rig(cfg.camera_rig).to_dict()
            manifest["camera_names"] = list(cams.camera_names)
            manifest["images"] = "float32 in [0, 1] (uint8 images divided by 255)"
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
        stale = out / "manifest.json"
        if stale.exists():
            stale.unlink()  # no manifest until every graph is in place
        for g in graphs.values():
            os.replace(tmp / g["file"], out / g["file"])
        os.replace(tmp / "manifest.json", out / "manifest.json")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return manifest


def export_onnx(checkpoint: str | Path, out_dir: str | Path, opset: int = DEFAULT_OPSET) -> dict:
    """Export a checkpoint's network to ONNX graphs and ``manifest.json`` in ``out_dir`` (module docstring).

    Returns:
        The manifest.

    Raises:
        InputError: no such or no usable checkpoint, a model kind without graphs, an unwritable
            ``out_dir``, or the onnx package missing.
    """
    require_onnx()
    path = Path(checkpoint)
    try:
        loaded = load_model(path)
    except FileNotFoundError:
        raise InputError("no such checkpoint", file=str(path)) from None
    return export_loaded(loaded, out_dir, opset, checkpoint=path)
