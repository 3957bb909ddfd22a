"""The ONNX Runtime back end: an exported folder behind the interface the planners call.

:func:`load_ort_model` reads a folder written by :func:`~multipark.export.onnx_export.export_onnx`
and returns a :class:`~multipark.model.load.LoadedModel` whose ``model`` is an :class:`OrtMultiPark`
(or :class:`OrtOnlyReg`, :class:`OrtParkingE2E`, :class:`OrtTransParking`): the torch network's ``encode`` / ``decode`` / ``generate`` with
torch tensors in and out, so :class:`~multipark.planner.learned.LearnedPlanner`,
:class:`~multipark.planner.beam.BeamDecoder` and :class:`~multipark.planner.camera_planner.CameraPlanner`
plan with it as they plan with the torch network (``runtime="onnx"``).

Incremental decoding: ``encode`` runs ``encoder.onnx`` once per plan and keeps the scene tokens'
cross-attention keys and values of every decoder layer; each segment step runs ``decoder_step.onnx``
once for all chains of all scenes (``(B, S)`` starts), against those cached keys and values. The
rollout of :meth:`OrtMultiPark.generate` is :meth:`~multipark.model.multipark_model.MultiPark.rollout`
in numpy on whole arrays (argmax, stop test and log-probabilities for every chain at once, no
Python per query or per chain); like the torch rollout, a step decodes only the chains still alive.

Sessions run with one intra-op thread by default (``threads``), sequential execution and every
graph optimisation.

:func:`onnx_export_for` gives the export folder of a checkpoint, exporting it into a cache
folder on first use (``$MULTIPARK_CACHE`` or ``~/.cache/multipark``, else the temporary folder,
under ``onnx/<name>-<sha256 prefix>``); an export whose manifest names another checkpoint hash or
another torch version is redone.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import torch

from multipark.io.errors import InputError
from multipark.model.config import ModelConfig
from multipark.model.load import LoadedModel, vehicle_of

ORT_HINT = "pip install multipark[onnx]"


def _ort():
    try:
        import onnxruntime
    except ImportError:
        raise InputError(f"the onnxruntime package is not installed: {ORT_HINT}") from None
    return onnxruntime


def read_manifest(folder: str | Path) -> dict:
    """The ``manifest.json`` of an export folder.

    Raises:
        InputError: no manifest, or not a MultiPark ONNX export.
    """
    path = Path(folder) / "manifest.json"
    if not path.is_file():
        raise InputError("not an ONNX export folder (no manifest.json)", file=str(folder))
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise InputError(f"unreadable manifest ({e})", file=str(path)) from None
    if not isinstance(manifest, dict) or manifest.get("format") != "multipark-onnx":
        raise InputError("not a MultiPark ONNX manifest", file=str(path))
    return manifest


class OrtGraphs:
    """One ONNX Runtime session per graph of an export folder."""

    def __init__(self, folder: str | Path, threads: int = 1) -> None:
        self._open(folder, threads)

    def __getstate__(self) -> dict:  # sessions do not pickle: worker processes reopen the folder
        return {"folder": str(self.folder), "threads": self.threads}

    def __setstate__(self, state: dict) -> None:
        self._open(state["folder"], state["threads"])

    def _open(self, folder: str | Path, threads: int) -> None:
        ort = _ort()
        self.folder = Path(folder)
        self.threads = threads
        self.manifest = read_manifest(folder)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.log_severity_level = 3
        self.sessions = {}
        self.outputs: dict[str, list[str]] = {}
        for name, g in self.manifest["graphs"].items():
            path = self.folder / g["file"]
            if not path.is_file():
                raise InputError(f"the export lacks {g['file']}", file=str(self.folder))
            self.sessions[name] = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
            self.outputs[name] = [o["name"] for o in g["outputs"]]

    def run(self, graph: str, feeds: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Run one graph; its outputs by name."""
        return dict(zip(self.outputs[graph], self.sessions[graph].run(None, feeds)))


def _np(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.ascontiguousarray(x, dtype=np.float32)


def _images(images) -> np.ndarray:
    """Camera images as the encoder graph reads them: float32 in ``[0, 1]`` (uint8 divided by 255)."""
    if isinstance(images, torch.Tensor):
        images = images.detach().cpu().numpy()
    images = np.asarray(images)
    if images.dtype == np.uint8:
        return images.astype(np.float32) / np.float32(255.0)
    return np.ascontiguousarray(images, dtype=np.float32)


class _Camera:
    """What a camera planner reads of a network's camera front end."""

    def __init__(self, names: list[str], image_shape: tuple[int, int]) -> None:
        self.camera_names = tuple(names)
        self.image_shape = image_shape


class _Encoder:
    def __init__(self, camera: _Camera | None) -> None:
        self.camera = camera


class OrtModel:
    """The part shared by the ONNX Runtime models: the encoder graph."""

    def __init__(self, graphs: OrtGraphs, config: ModelConfig) -> None:
        self.graphs = graphs
        self.config = config
        camera = None
        if config.camera_mode:
            spec = {s["name"]: s for s in graphs.manifest["graphs"]["encoder"]["inputs"]}["images"]
            camera = _Camera(graphs.manifest["camera_names"], tuple(spec["shape"][-2:]))
        self.encoder = _Encoder(camera)  # encoder.camera.camera_names, as on the torch network

    def eval(self) -> OrtModel:
        return self

    def to(self, *args, **kwargs) -> OrtModel:
        return self

    def encode(self, bev, target_pose, images=None) -> dict:
        """As the torch network's ``encode``: ``memory``, ``memory_pos``, ``target_pose``, ``occ_logits``,
        ``psd_logits`` (torch tensors), and for MultiPark the cached ``cross_k`` / ``cross_v`` (numpy)."""
        feeds = {"bev": _np(bev), "target_pose": _np(target_pose)}
        if self.config.camera_mode:
            if images is None:
                raise ValueError("a camera-mode model needs images (B, C, 3, H, W)")
            feeds["images"] = _images(images)
        out = self.graphs.run("encoder", feeds)
        scene = {k: torch.from_numpy(out[k]) for k in ("memory", "memory_pos", "occ_logits", "psd_logits")}
        scene["target_pose"] = torch.from_numpy(feeds["target_pose"])
        scene["np_target_pose"] = feeds["target_pose"]
        for k in ("cross_k", "cross_v"):
            if k in out:
                scene[k] = out[k]
        return scene


def _log_sigmoid(x: np.ndarray) -> np.ndarray:
    return np.minimum(x, 0.0) - np.log1p(np.exp(-np.abs(x)))


def _take(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``a[..., q]`` per element: ``(B, K, N)`` and ``(B, K)`` -> ``(B, K)``."""
    return np.take_along_axis(a, q[..., None], axis=-1)[..., 0]


class OrtMultiPark(OrtModel):
    """MultiPark (and its variants) on ONNX Runtime; see the module docstring.

    ``decode`` and ``generate`` mirror :class:`~multipark.model.multipark_model.MultiPark`'s.
    """

    segment_queries = True  # decodes segment queries from given starts: beam decoding applies
    decode_live_only = True  # the beam decodes only its live chains (BeamDecoder.decode)

    def step(self, scene: dict, starts: np.ndarray, index: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """One decoder step for ``(B', S, 3)`` starts of the scenes ``index`` (all when ``None``): numpy outputs."""
        k, v, tp = scene["cross_k"], scene["cross_v"], scene["np_target_pose"]
        if index is not None:
            k, v, tp = k[index], v[index], tp[index]
        return self.graphs.run("decoder_step", {"starts": np.ascontiguousarray(starts, dtype=np.float32),
                                                "target_pose": tp, "cross_k": k, "cross_v": v})

    def decode(self, scene: dict, starts) -> dict[str, torch.Tensor]:
        """``(B, S, 3)`` start poses -> ``ds``, ``kappa``, ``score_logits``, ``valid_logits`` (and ``logp``,
        ``waypoints``) as torch tensors, as :meth:`MultiPark.decode` gives them."""
        return {name: torch.from_numpy(a) for name, a in self.step(scene, _np(starts)).items()}

    def _decode_alive(self, scene: dict, start: np.ndarray, rows: np.ndarray, alive: np.ndarray):
        """The live chains' next segment in their gear row (:meth:`MultiPark._decode_alive`), others zero."""
        b, k = alive.shape
        if alive.all():
            d = self.step(scene, start)
            bi, ki = np.arange(b)[:, None], np.arange(k)[None, :]
            return tuple(d[n][bi, ki, rows] for n in ("logp", "valid_logits", "ds", "kappa", "waypoints"))
        sb = np.flatnonzero(alive.any(1))
        n = max(int(alive.sum(1).max()), 1)
        order = np.argsort(~alive[sb], axis=1, kind="stable")[:, :n]  # live chains first
        bs = sb[:, None]
        d = self.step(scene, start[bs, order], sb)
        bj, kj = np.arange(len(sb))[:, None], np.arange(n)[None, :]
        r = rows[bs, order]
        out = []
        for name in ("logp", "valid_logits", "ds", "kappa", "waypoints"):
            live = d[name][bj, kj, r]
            full = np.zeros((b, k) + live.shape[2:], dtype=live.dtype)
            full[bs, order] = live
            out.append(full)
        return tuple(out)

    def rollout(self, scene: dict, top_k: int = 1) -> dict[str, np.ndarray]:
        """:meth:`MultiPark.rollout` (inference, no ``include``), numpy arrays out."""
        cfg = self.config
        pad = cfg.pad_index
        if not 1 <= top_k <= pad:
            raise ValueError(f"top_k must be in [1, {pad}], got {top_k}")
        b = scene["np_target_pose"].shape[0]
        d0 = self.step(scene, np.zeros((b, 1, 3), dtype=np.float32))
        logp0 = d0["logp"][:, 0]  # (B, 2, N_q)
        first = np.argsort(-logp0[..., :pad], axis=-1, kind="stable")[..., :top_k]  # (B, 2, k)
        rows = np.broadcast_to(np.arange(2).reshape(1, 2, 1), first.shape).reshape(b, -1)
        queries = first.reshape(b, -1)
        k = rows.shape[1]
        bi, ki = np.arange(b)[:, None], np.arange(k)[None, :]
        gear = (1 - 2 * rows).astype(np.float32)
        start = np.zeros((b, k, 3), dtype=np.float32)
        ds, kappa = d0["ds"][:, 0][bi, rows, queries], d0["kappa"][:, 0][bi, rows, queries]
        wp = d0["waypoints"][:, 0][bi, rows, queries]
        log_score = logp0[bi, rows, queries]
        alive = np.ones((b, k), dtype=bool)
        rec: dict[str, list[np.ndarray]] = {"gear": [], "ds": [], "kappa": [], "waypoints": [], "segment_mask": []}
        zero = np.float32(0.0)
        for j in range(cfg.n_segments):
            if j > 0:
                seg_rows = (gear < 0).astype(np.int64)
                logp, valid_all, ds_all, kappa_all, wp_all = self._decode_alive(scene, start, seg_rows, alive)
                q = logp.argmax(-1)
                valid_logit = _take(valid_all, q)
                is_pad = q == pad
                stop = alive & (is_pad | (valid_logit < 0.0))
                stop_logp = np.where(is_pad, logp[..., pad], _log_sigmoid(-valid_logit)).astype(np.float32)
                go = alive & ~stop
                log_score = log_score + np.where(stop, stop_logp, zero) + np.where(go, _take(logp, q), zero)
                ds, kappa, wp = _take(ds_all, q), kappa_all[bi, ki, q], wp_all[bi, ki, q]
                alive = go
            wp = np.where(alive[..., None, None], wp, start[..., None, :])
            rec["waypoints"].append(wp)
            rec["ds"].append(np.where(alive, ds, zero))
            rec["kappa"].append(np.where(alive[..., None], kappa, zero))
            rec["gear"].append(np.where(alive, gear, zero).astype(np.int64))
            rec["segment_mask"].append(alive)
            start = wp[..., -1, :]
            gear = -gear
            if not alive.any():
                for _ in range(j + 1, cfg.n_segments):
                    rec["waypoints"].append(np.broadcast_to(start[..., None, :], wp.shape))
                    rec["ds"].append(np.zeros_like(ds))
                    rec["kappa"].append(np.zeros_like(kappa))
                    rec["gear"].append(np.zeros_like(rec["gear"][-1]))
                    rec["segment_mask"].append(np.zeros_like(alive))
                break
        out = {name: np.stack(v, axis=2) for name, v in rec.items()}
        out["num_segments"] = out["segment_mask"].sum(-1)
        out["final_pose"] = start
        out["log_score"] = log_score.astype(np.float32)
        out["branch_row"], out["branch_query"] = rows.astype(np.int64), queries.astype(np.int64)
        return out

    def generate(self, bev, target_pose, top_k: int = 1, images=None, scene: dict | None = None) -> dict:
        """:meth:`MultiPark.generate`: candidates best first, torch tensors out."""
        scene = self.encode(bev, target_pose, images) if scene is None else scene
        out = self.rollout(scene, top_k)
        order = np.argsort(-out["log_score"], axis=-1, kind="stable")
        for name, v in out.items():
            idx = order.reshape(order.shape + (1,) * (v.ndim - 2))
            out[name] = np.take_along_axis(v, idx, axis=1)
        final = out["final_pose"]
        yaw = np.remainder(final[..., 2:] + np.float32(np.pi), np.float32(2.0 * np.pi)) - np.float32(np.pi)
        out["final_pose"] = np.concatenate([final[..., :2], yaw], axis=-1)
        ls = out["log_score"]
        e = np.exp(ls - ls.max(-1, keepdims=True))
        out["score"] = (e / e.sum(-1, keepdims=True)).astype(np.float32)
        return {name: torch.from_numpy(np.ascontiguousarray(v)) for name, v in out.items()}


class OrtParkingE2E(OrtModel):
    """ParkingE2E on ONNX Runtime: greedy token-by-token decoding with ``token_step.onnx``, as
    :meth:`~multipark.model.baselines.parking_e2e.ParkingE2E.generate` decodes (no key / value cache)."""

    def __init__(self, graphs: OrtGraphs, config: ModelConfig) -> None:
        super().__init__(graphs, config)
        from multipark.model.baselines.coord_tokens import CoordTokenizer

        self.tokenizer = CoordTokenizer(config)
        self.max_len = 2 * config.path_points + 2

    def generate(self, bev, target_pose, top_k: int = 1, images=None, scene: dict | None = None) -> dict:
        from multipark.model.baselines.waypoint_path import chunk_output, points_to_chunks

        tok, cfg = self.tokenizer, self.config
        scene = self.encode(bev, target_pose, images) if scene is None else scene
        memory, pos = scene["memory"].numpy(), scene["memory_pos"].numpy()
        b = memory.shape[0]
        seq = np.full((b, 1), tok.bos, dtype=np.int64)
        done = np.zeros(b, dtype=bool)
        log_score = np.zeros(b, dtype=np.float32)
        allowed_x = np.full(tok.vocab, -np.inf, dtype=np.float32)
        allowed_x[: tok.n_bins] = 0.0
        allowed_y = allowed_x.copy()
        allowed_x[tok.eos] = 0.0
        for position in range(1, self.max_len):
            logits = self.graphs.run("token_step", {"tokens": seq, "memory": memory, "memory_pos": pos})["logits"]
            logp = _log_softmax(logits + (allowed_x if position % 2 == 1 else allowed_y))
            nxt = logp.argmax(-1)
            log_score = log_score + np.where(done, np.float32(0.0), _take(logp[:, None], nxt[:, None])[:, 0])
            nxt = np.where(done, tok.pad, nxt)
            seq = np.concatenate([seq, nxt[:, None]], axis=1)
            done = done | (nxt == tok.eos)
            if done.all():
                break
        like = torch.zeros(1)
        chunks = [[points_to_chunks(p.double().numpy(), cfg.n_segments, cfg.n_pieces, cfg.kappa_max)]
                  for p in tok.decode(torch.from_numpy(seq))]
        out = chunk_output(chunks, cfg, like)
        out["log_score"] = torch.from_numpy(log_score)[:, None]
        out["score"] = torch.ones_like(out["log_score"])
        return out


class OrtOnlyReg(OrtMultiPark):
    """OnlyReg on ONNX Runtime: :class:`~multipark.model.baselines.only_reg.OnlyReg`'s one regressed path."""

    def rollout(self, scene: dict, top_k: int = 1) -> dict[str, np.ndarray]:
        """Both gears' chains (``top_k`` not used); ``log_score`` also counts the first segment's validity."""
        out = super().rollout(scene, 1)
        b = scene["np_target_pose"].shape[0]
        v0 = self.step(scene, np.zeros((b, 1, 3), dtype=np.float32))["valid_logits"][:, 0, :, 0]  # (B, 2)
        out["log_score"] = (out["log_score"] + np.take_along_axis(_log_sigmoid(v0), out["branch_row"], 1)
                            ).astype(np.float32)
        return out

    def generate(self, bev, target_pose, top_k: int = 1, images=None, scene: dict | None = None) -> dict:
        out = super().generate(bev, target_pose, 1, images=images, scene=scene)
        out = {name: v[:, :1] for name, v in out.items()}
        out["score"] = torch.ones_like(out["log_score"])
        return out


class OrtTransParking(OrtModel):
    """TransParking on ONNX Runtime: greedy lockstep decoding of both streams with ``stream_step.onnx``, as
    :meth:`~multipark.model.baselines.trans_parking.TransParking.generate` decodes."""

    def __init__(self, graphs: OrtGraphs, config: ModelConfig) -> None:
        super().__init__(graphs, config)
        from multipark.model.baselines.coord_tokens import CoordTokenizer

        self.tokenizer = CoordTokenizer(config)
        self.max_len = config.path_points + 2

    def generate(self, bev, target_pose, top_k: int = 1, images=None, scene: dict | None = None) -> dict:
        from multipark.model.baselines.waypoint_path import chunk_output, points_to_chunks

        tok, cfg = self.tokenizer, self.config
        scene = self.encode(bev, target_pose, images) if scene is None else scene
        memory, pos = scene["memory"].numpy(), scene["memory_pos"].numpy()
        b = memory.shape[0]
        xs = np.full((b, 1), tok.bos, dtype=np.int64)
        ys = xs.copy()
        done = np.zeros(b, dtype=bool)
        log_score = np.zeros(b, dtype=np.float32)
        allow_x = np.full(tok.vocab, -np.inf, dtype=np.float32)
        allow_x[: tok.n_bins] = 0.0
        allow_y = allow_x.copy()
        allow_x[tok.eos] = 0.0
        zero = np.float32(0.0)
        for _ in range(1, self.max_len):
            out = self.graphs.run("stream_step", {"x_tokens": xs, "y_tokens": ys, "memory": memory, "memory_pos": pos})
            px, py = _log_softmax(out["x_logits"] + allow_x), _log_softmax(out["y_logits"] + allow_y)
            nx, ny = px.argmax(-1), py.argmax(-1)
            end = nx == tok.eos
            step_logp = _take(px[:, None], nx[:, None])[:, 0] + np.where(end, zero, _take(py[:, None], ny[:, None])[:, 0])
            log_score = log_score + np.where(done, zero, step_logp)
            nx = np.where(done, tok.pad, nx)
            ny = np.where(done | end, tok.pad, ny)
            xs, ys = np.concatenate([xs, nx[:, None]], 1), np.concatenate([ys, ny[:, None]], 1)
            done = done | end
            if done.all():
                break
        chunks = []
        for x_row, y_row in zip(torch.from_numpy(xs[:, 1:]), torch.from_numpy(ys[:, 1:])):
            stop = (x_row == tok.eos) | (x_row == tok.pad)
            n = int(stop.nonzero()[0, 0]) if bool(stop.any()) else x_row.numel()
            pts = torch.stack([tok.to_metres(x_row[:n], 0), tok.to_metres(y_row[:n], 1)], dim=-1)
            chunks.append([points_to_chunks(pts.double().numpy(), cfg.n_segments, cfg.n_pieces, cfg.kappa_max)])
        out = chunk_output(chunks, cfg, torch.zeros(1))
        out["log_score"] = torch.from_numpy(log_score)[:, None]
        out["score"] = torch.ones_like(out["log_score"])
        return out


def _log_softmax(z: np.ndarray) -> np.ndarray:
    m = z.max(-1, keepdims=True)
    return z - (m + np.log(np.exp(z - m).sum(-1, keepdims=True)))


ORT_MODELS = {"multipark": OrtMultiPark, "onlyreg": OrtOnlyReg, "parkinge2e": OrtParkingE2E,
              "transparking": OrtTransParking}


def load_ort_model(folder: str | Path, threads: int = 1) -> LoadedModel:
    """The network of an export folder on ONNX Runtime, with its config and vehicle.

    Raises:
        InputError: not an export folder, a graph missing, or onnxruntime not installed.
    """
    graphs = OrtGraphs(folder, threads)
    m = graphs.manifest
    try:
        config = ModelConfig.from_dict(m["model"])
        vehicle = vehicle_of(m.get("vehicle", {}))
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"unusable manifest: {e}", file=str(Path(folder) / "manifest.json")) from None
    if config.kind not in ORT_MODELS:
        raise InputError(f"no ONNX Runtime back end for {config.kind} models", file=str(folder))
    model = ORT_MODELS[config.kind](graphs, config)
    return LoadedModel(model=model, config=config, vehicle=vehicle, step=m.get("step"))


def cache_root() -> Path:
    """Where :func:`onnx_export_for` keeps exports (module docstring)."""
    env = os.environ.get("MULTIPARK_CACHE")
    if env:
        return Path(env) / "onnx"
    home = Path.home() / ".cache" / "multipark"
    try:
        home.mkdir(parents=True, exist_ok=True)
        if os.access(home, os.W_OK):
            return home / "onnx"
    except OSError:
        pass
    return Path(tempfile.gettempdir()) / "multipark" / "onnx"


def onnx_export_for(checkpoint: str | Path) -> Path:
    """The export folder of ``checkpoint``: a folder with a manifest as given, else the cached export of the
    file (made now when missing or stale).

    Raises:
        FileNotFoundError: no such checkpoint. InputError: not exportable, or onnx missing.
    """
    from multipark.export.onnx_export import export_onnx, file_sha256

    path = Path(checkpoint)
    if path.is_dir() and (path / "manifest.json").is_file():
        return path
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    sha = file_sha256(path)
    folder = cache_root() / f"{path.stem}-{sha[:16]}"
    if (folder / "manifest.json").is_file():
        try:
            m = read_manifest(folder)
            if m.get("checkpoint_sha256") == sha and m.get("torch") == torch.__version__:
                return folder
        except InputError:
            pass
    export_onnx(path, folder)
    return folder


def load_onnx_for(checkpoint: str | Path, threads: int = 1) -> LoadedModel:
    """:func:`load_ort_model` of :func:`onnx_export_for` ``(checkpoint)``."""
    _ort()
    return load_ort_model(onnx_export_for(checkpoint), threads)
