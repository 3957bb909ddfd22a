"""Planning latency, torch against ONNX Runtime, batch 1 on one thread (the paper's Table II).

For each planner row and each runtime the same scenes are planned one at a time (``plan(scene)``,
batch 1), after ``--warmup`` scenes; per scene the whole plan is timed (rasterising, the network,
decoding, conversion and selection) and the network alone (the time spent in the network's calls
during that plan: torch ``encode`` / ``decode`` / ``token_logits`` / ``stream_logits``; ONNX Runtime
session runs).
Rows:

- MultiPark rollout, ``top_k 1``: the paper's two chains (forward-first, backward-first), argmax;
- MultiPark rollout, ``top_k 4``: eight chains (the rollout's default branching until it became 15);
- MultiPark default: beam decoding as ``multipark plan`` runs it (its default first-segment branching,
  ``BEAM_TOP_K``, and the default :class:`~multipark.planner.beam.BeamConfig`
  (its bound, and its wider retry for the scenes the first search leaves unsettled), safety selection;
  ``--also FILE …`` adds this row on other scene files (the complex and extreme suites: tight scenes
  take the retry, so they plan slower);
- ParkingE2E: greedy token-by-token decoding, with ``--parkinge2e PATH`` (no checkpoint is shipped;
  the row is skipped with a note without one); likewise TransParking (``--transparking``) and OnlyReg
  (``--onlyreg``), the other models of the benchmark's Table II, rows only when given.

Torch runs the shipped checkpoint as the planner runs it (its encoder under bfloat16 autocast where
the checkpoint says so); ONNX Runtime runs the float32 export (``multipark export``), one intra-op
thread. The process is pinned to one CPU. The table gives median and p95 milliseconds, the
ONNX Runtime speed-up, and the share of scenes where ONNX Runtime selects the same path as torch
in float32 (the network the export holds, also run) and as torch as shipped. The scenes are the first ``--n`` of the fixed normal suite
(``runs/suites/test-normal.json``; generated from its seed when the file is missing).

    python benchmarks/bench_latency.py --n 100 --out docs/benchmarks/latency.md
    python benchmarks/bench_latency.py --n 5 --warmup 1 --out /tmp/latency.md      # smoke test
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core, before numpy loads

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from machine import cpu_name, pin_one_cpu  # noqa: E402  (benchmarks/machine.py, beside this script)

SUITE = Path("runs/suites/test-normal.json")


def _scenes(path: Path, n: int) -> tuple[list, str]:
    from multipark.dataset.splits import TEST_SEED
    from multipark.io.scene_io import read_scenes
    from multipark.scenes.generator import generate_scenes

    if path.is_file():
        return read_scenes(path, require_scenes=True)[:n], f"the first {n} scenes of `{path}` (seed {TEST_SEED})"
    return generate_scenes("normal", "mixed", n, TEST_SEED), \
        f"{n} normal scenes, mixed slot types, seed {TEST_SEED} (the fixed normal suite; `{path}` was missing)"


class _NetworkClock:
    """Accumulates the time spent in a planner's network calls (wrapping them on the model instance)."""

    def __init__(self, model) -> None:
        self.ms = 0.0
        self.calls = 0
        if hasattr(model, "graphs"):  # ONNX Runtime: every session run
            self._wrap(model.graphs, "run")
        else:
            for name in ("encode", "decode", "token_logits", "stream_logits"):
                if hasattr(model, name):
                    self._wrap(model, name)

    def _wrap(self, obj, name: str) -> None:
        inner = getattr(obj, name)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.ms += (time.perf_counter() - t0) * 1000.0
                self.calls += 1

        object.__setattr__(obj, name, timed)


def _beam_label() -> str:
    """The default beam's sizes, in words."""
    from multipark.planner.beam import BeamConfig

    c = BeamConfig()
    text = f"beam {c.width} x {c.branch}, {c.max_segments} segments"
    if c.retry_width is not None:
        text += f"; retry {c.retry_width} x {c.retry_branch}, {c.retry_segments} segments, where unsettled"
    return text + ("; bounded" if c.bound else "")


def _planner(checkpoint, runtime: str, decoding: str, top_k: int | None):
    """A learned planner; runtime ``torch-fp32`` is torch with the encoder's bfloat16 autocast off (as exported)."""
    from multipark.planner.learned import LearnedPlanner

    planner = LearnedPlanner(checkpoint, top_k=top_k, decoding=decoding,
                             runtime="torch" if runtime == "torch-fp32" else runtime)
    if runtime == "torch-fp32":
        planner.model.encoder.bev_encoder.bf16 = False
    return planner


def _time(planner, scenes: list, warmup: int) -> dict:
    clock = _NetworkClock(planner.model)
    for s in scenes[:warmup]:
        planner.plan(s)
    plan_ms, net_ms, ends, calls = [], [], [], []
    for s in scenes:
        clock.ms, clock.calls = 0.0, 0
        t0 = time.perf_counter()
        p = planner.plan(s)
        plan_ms.append((time.perf_counter() - t0) * 1000.0)
        net_ms.append(clock.ms)
        calls.append(clock.calls)
        ends.append((tuple(g.gear for g in p.path.segments), p.path.segments[-1].poses[-1].copy()) if p.ok else None)
    return {"plan": plan_ms, "net": net_ms, "ends": ends, "calls": calls}


def _stat(v: list[float]) -> str:
    return f"{np.median(v):.1f} / {np.percentile(v, 95):.1f}"


def _same(a: list, b: list, tol: float) -> float:
    """Share of scenes whose selected paths have the same gears and final poses within ``tol`` (m, rad)."""
    same = [(x is None and y is None) or (x is not None and y is not None and x[0] == y[0]
                                          and np.abs(x[1] - y[1]).max() <= tol) for x, y in zip(a, b)]
    return float(np.mean(same))


def main(argv: list[str] | None = None) -> int:
    from multipark.planner.learned import BEAM_TOP_K  # after the thread settings above
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=100, help="scenes (default: 100)")
    ap.add_argument("--warmup", type=int, default=5, help="scenes planned before timing each planner (default: 5)")
    ap.add_argument("--scenes", type=Path, default=SUITE, help=f"scene file (default: {SUITE})")
    ap.add_argument("--checkpoint", default=None, help="MultiPark checkpoint (default: the shipped one)")
    ap.add_argument("--parkinge2e", default=None, help="ParkingE2E checkpoint (no row without one)")
    ap.add_argument("--transparking", default=None, help="TransParking checkpoint (optional row)")
    ap.add_argument("--onlyreg", default=None, help="OnlyReg checkpoint (optional row)")
    ap.add_argument("--also", type=Path, nargs="*", default=[],
                    help="more scene files (e.g. the complex and extreme suites): a MultiPark-default row each")
    ap.add_argument("--out", type=Path, default=None, help="Markdown file to write (e.g. docs/benchmarks/latency.md)")
    args = ap.parse_args(argv)

    import onnxruntime
    import torch

    from multipark.planner.learned import DEFAULT_CHECKPOINT

    pinned = pin_one_cpu()
    torch.set_num_threads(1)
    scenes, data = _scenes(args.scenes, args.n)
    sets = {"main": scenes}
    ckpt = args.checkpoint or DEFAULT_CHECKPOINT
    rows = [("MultiPark rollout, top_k 1 (the paper's two chains)", ckpt, "rollout", 1),
            ("MultiPark rollout, top_k 4 (8 chains)", ckpt, "rollout", 4),
            (f"MultiPark default ({_beam_label()}, {BEAM_TOP_K} first-segment branches)", ckpt, "beam", None)]
    also = []
    for path in args.also:
        extra, what = _scenes(path, args.n)
        sets[str(path)] = extra
        label = f"MultiPark default, on {path.stem}"
        also.append((label, ckpt, "beam", None, str(path)))
        data += f"; *{label}*: {what}"
    notes = []
    for name, label, path, required in (("parkinge2e", "ParkingE2E (greedy tokens)", args.parkinge2e, True),
                                        ("transparking", "TransParking (greedy lockstep streams)", args.transparking,
                                         False),
                                        ("onlyreg", "OnlyReg (one regressed path)", args.onlyreg, False)):
        if path and Path(path).is_file():
            rows.append((label, path, "rollout", 1))
        elif path:
            notes.append(f"{label.split(' ')[0]}: skipped, no such checkpoint {path}")
        elif required:
            notes.append(f"{label.split(' ')[0]}: skipped, no checkpoint given (`--{name} PATH`; none is shipped)")
    results = {}
    bf16 = any(getattr(_planner(path, "torch", "rollout", 1).model_config, "encoder_bf16", False)
               for _, path, *_ in rows)
    runtimes = ("torch", "torch-fp32", "onnx") if bf16 else ("torch", "onnx")
    rows = [(*r, "main") for r in rows] + also
    for label, path, decoding, top_k, which in rows:
        for runtime in runtimes:
            planner = _planner(path, runtime, decoding, top_k)
            results[label, runtime] = _time(planner, sets[which], args.warmup)
            r = results[label, runtime]
            sys.stderr.write(f"{label} [{runtime}]: plan {_stat(r['plan'])} ms, network {_stat(r['net'])} ms\n")

    lines = ["| planner | torch plan | torch network | ORT plan | ORT network | ORT speed-up (plan / network) "
             "| same path as torch float32 | same choice as torch | ORT network calls per plan (median / max) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for label, *_ in rows:
        t, o = results[label, "torch"], results[label, "onnx"]
        f32 = results.get((label, "torch-fp32"), t)
        up = (f"{np.median(t['plan']) / np.median(o['plan']):.2f}x / "
              f"{np.median(t['net']) / max(np.median(o['net']), 1e-9):.2f}x")
        lines.append(f"| {label} | {_stat(t['plan'])} | {_stat(t['net'])} | {_stat(o['plan'])} | {_stat(o['net'])} "
                     f"| {up} | {_same(f32['ends'], o['ends'], 1e-3):.0%} | {_same(t['ends'], o['ends'], 0.05):.0%} "
                     f"| {np.median(o['calls']):.0f} / {max(o['calls'])} |")
    e2e = [lab for lab, *_ in rows if lab.startswith("ParkingE2E")]
    if e2e:
        for runtime in ("torch", "onnx"):
            ratio = np.median(results[e2e[0], runtime]["plan"]) / np.median(
                results[rows[2][0], runtime]["plan"])
            notes.append(f"ParkingE2E / MultiPark default, both on {runtime}: {ratio:.2f}x (median plan time)")
    command = "python benchmarks/bench_latency.py " + " ".join(sys.argv[1:] if argv is None else argv)
    text = "\n".join([
        "# Planning latency: torch and ONNX Runtime", "",
        "Batch 1, one thread, median / p95 milliseconds per scene, after "
        f"{args.warmup} warm-up scenes per planner. *Plan*: the whole `plan(scene)` (rasterising, network, "
        "decoding, selection); *network*: the time inside the network's calls during the plan (torch "
        "`encode` / `decode` / `token_logits` / `stream_logits`; ONNX Runtime session runs). Torch runs the "
        "checkpoint as the planner does (its encoder under bfloat16 autocast where the checkpoint says so); ONNX Runtime runs "
        "its float32 export. *Same path as torch float32*: scenes where ONNX Runtime selects a path with the same "
        "gears and final pose (within 1 mm / 1 mrad) as torch with the bfloat16 autocast off (the network the "
        "export holds; timed too, not shown); *same choice as torch*: the same against torch as shipped, "
        "within 5 cm / 0.05 rad (bfloat16 rounding moves the chunks a little, and sometimes the choice). "
        "*Network calls*: ONNX Runtime session runs per plan (the encoder, then one per decoding step: the "
        "beam's segment steps, ParkingE2E's tokens).", "",
        *lines, "",
        *[f"- {n}" for n in notes], *([""] if notes else []),
        f"- machine: {cpu_name()}, {platform.system()} {platform.release()}, {pinned}, "
        f"{os.cpu_count()} CPUs visible",
        f"- software: Python {platform.python_version()}, torch {torch.__version__}, "
        f"onnxruntime {onnxruntime.__version__}",
        f"- data: {data}",
        f"- checkpoint: `{ckpt}`",
        f"- command: `{command}`", ""])
    sys.stdout.write(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
