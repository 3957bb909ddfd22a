"""Evaluate the camera-mode checkpoint on the fixed test suites and write its model card.

    python scripts/camera_card.py --run runs/multipark_camera --weights multipark/assets/multipark_camera.pt \\
        --raster-weights multipark/assets/multipark_default.pt --suites runs/suites --scenes 100 \\
        --dlp ../shared/data/dlp_dev.json --workers 2 --out multipark/assets/MODEL_CARD_camera.md

What it measures, on the first ``--scenes`` scenes of each fixed suite ``SUITES/test-{normal,
complex,extreme}.json`` (and, with ``--dlp``, of the real Dragon Lake Parking scenes):

- perception: OCC IoU and PSD IoU of the network's heads within ±``--radius`` m of the ego
  (:func:`multipark.camera.perception.pool_iou`: cells at p ≥ the camera planner's OCC threshold
  against the true rasters of the data engine, pooled over the scenes; the mean per-scene IoU
  beside it), per difficulty; target OCC IoU ≥ 0.70; where the planner's threshold is not 0.5,
  the figures at p ≥ 0.5 too;
- planning in camera mode (the images rendered from each scene's start by the camera sensor with the
  look seed ``--camera-seed``; the planner reads only them and the picked slot), scored exactly on
  the true obstacles by :func:`multipark.metrics.evaluate.evaluate`: success with its 95 % Wilson
  interval, collision rate, per difficulty and per difficulty x slot type;
- the raster checkpoint ``--raster-weights`` (the shipped one) planned on the same scenes in the same
  run, as ``multipark plan`` runs it (beam decoding, safety selection): the camera / raster success
  ratio per difficulty (target ≥ 0.85) and the collision target ≤ 0.10;
- plan time, batch 1, one thread, on up to ``--timing-scenes`` normal scenes: the camera planner
  on a rendered observation (render excluded), the whole pipeline (render included) and the
  rendering alone, beside the raster planner's whole ``plan``.

The card also states how the checkpoint was made (the command, the run's config fields, the
parameters, the dataset with its camera images, the minutes of optimizer steps from
``RUN/train.csv``). Metrics JSONs (per set: ``camera-*.json``, ``raster-*.json``,
``camera-perception-*.json``; ``camera-card.json``: every figure of the card) go to
``--eval-dir`` (default ``RUN/eval``). Helpers shared with the raster card are imported from
``scripts/model_card.py``.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch
import yaml
from model_card import BEAM, COLS, LEVELS, cell_table, fmt, score, succ_text

from multipark.camera.perception import DEFAULT_THRESHOLD, perception_rasters, pool_iou
from multipark.dataset.stats import dataset_stats
from multipark.io.atomic import read_json, write_bytes_atomic, write_json_atomic
from multipark.io.scene_io import read_scenes
from multipark.io.torch_file import read_torch_file
from multipark.planner.factory import CAMERA_CHECKPOINT, CAMERA_TRAIN_COMMAND, learned_planner
from multipark.planner.learned import DEFAULT_CHECKPOINT

OCC_TARGET = 0.70  # OCC IoU within ±10 m
RATIO_TARGET = 0.85  # camera success / raster success, per difficulty
COLL_TARGET = 0.10  # camera-mode collision rate, per difficulty
CAMERA, RASTER = "camera", "raster"  # row labels


def machine() -> str:
    """The machine the figures were measured on, in one line."""
    return (f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"torch {torch.__version__} with {torch.get_num_threads()} thread(s)")


def train_minutes(run: Path) -> tuple[float | None, int | None]:
    """Minutes of optimizer steps in ``run/train.csv`` (as scripts/model_card.py sums them: each logged
    interval's steps times its seconds per step; a step logged twice, after a resume, counts once) and
    the last step; ``(None, None)`` without the file."""
    path = run / "train.csv"
    if not path.exists():
        return None, None
    with open(path, newline="") as f:
        by_step = {int(r["step"]): float(r["sec_per_step"]) for r in csv.DictReader(f)}
    if not by_step:
        return None, None
    steps = sorted(by_step)
    sec = [by_step[s] for s in steps]
    total = sec[0] * steps[0] + sum(s * (b - a) for s, a, b in zip(sec[1:], steps[:-1], steps[1:]))
    return total / 60.0, steps[-1]


def camera_files(data_dir: Path) -> dict:
    """The camera images of a dataset folder: rig, JPEG quality and bytes on disk (``{}`` if none)."""
    meta_path = data_dir / "cameras" / "cameras.json"
    if not meta_path.exists():
        return {}
    meta = read_json(meta_path)
    size = sum(p.stat().st_size for p in (data_dir / "cameras").glob("shard-*.zip"))
    cams = meta.get("rig", {}).get("cameras", [])
    return {"quality": meta.get("quality"), "bytes": size,
            "cameras": [f"{c['name']} ({c['model']}, {c['width']} x {c['height']}, fov {c.get('fov_deg', '?')}°)"
                        for c in cams]}


def shown(path: str | Path) -> str:
    """``path`` relative to the working folder where it lies below it (the card names repository paths)."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def weights_step(path: str | Path) -> int | None:
    """The optimizer step a weights or checkpoint file says it holds, if it says."""
    step = read_torch_file(path, map_location="cpu").get("step")
    return int(step) if isinstance(step, int) else None


def ms(x) -> str:
    x = np.asarray(x, dtype=float)
    return f"median {np.median(x):.0f} ms, p95 {np.percentile(x, 95):.0f} ms" if len(x) else "–"


def iou_text(v) -> str:
    return "–" if v is None else f"{v:.3f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", default="runs/multipark_camera", help="the training run (config.yaml, train.csv)")
    ap.add_argument("--weights", default=str(CAMERA_CHECKPOINT),
                    help="the camera-mode weights or checkpoint (default: the shipped one)")
    ap.add_argument("--raster-weights", default=str(DEFAULT_CHECKPOINT),
                    help="the raster checkpoint scored beside it (default: the shipped one)")
    ap.add_argument("--suites", default="runs/suites", help="folder of test-{normal,complex,extreme}.json")
    ap.add_argument("--scenes", type=int, default=100, help="first N scenes of each suite (default: 100)")
    ap.add_argument("--dlp", default="", help="also score the first N of these real scenes (e.g. ../shared/data/dlp_dev.json)")
    ap.add_argument("--workers", type=int, default=2, help="planning processes, one thread each (default: 2)")
    ap.add_argument("--camera-seed", type=int, default=0, help="seed of the rendered images' look (default: 0)")
    ap.add_argument("--top-k", type=int, default=None,
                    help="first-segment branches per gear (default: each decoding's, as `multipark plan`)")
    ap.add_argument("--radius", type=float, default=10.0, help="perception: half side of the scored box [m]")
    ap.add_argument("--timing-scenes", type=int, default=100, help="normal scenes timed at batch 1 (default: 100)")
    ap.add_argument("--eval-dir", default="", help="where the metrics JSONs go (default: RUN/eval)")
    ap.add_argument("--note", default="", help="a paragraph on how the weights relate to the command")
    ap.add_argument("--train-command", default=CAMERA_TRAIN_COMMAND)
    ap.add_argument("--out", default="multipark/assets/MODEL_CARD_camera.md", help="the card to write")
    args = ap.parse_args()
    if args.scenes < 1 or args.workers < 1 or args.timing_scenes < 0:
        ap.error("--scenes and --workers must be at least 1, --timing-scenes at least 0")
    torch.set_num_threads(1)
    run = Path(args.run)
    eval_dir = Path(args.eval_dir) if args.eval_dir else run / "eval"
    eval_dir.mkdir(parents=True, exist_ok=True)

    # ------------------------------------------------------------------ scenes
    sets: dict[str, list] = {}
    suite_meta = {}
    for d in LEVELS:
        path = Path(args.suites) / f"test-{d}.json"
        sets[d] = read_scenes(path)[: args.scenes]
        suite_meta[d] = read_json(path).get("suite", {})
    if args.dlp and Path(args.dlp).exists():
        sets["dlp"] = read_scenes(args.dlp)[: args.scenes]
    seeds = sorted({m.get("seed") for m in suite_meta.values() if m.get("seed") is not None})
    data_line = (f"Data: the first {args.scenes} scenes of each fixed suite `{args.suites}/test-{{{','.join(LEVELS)}}}"
                 f".json` (mixed slot types, suite seed {', '.join(map(str, seeds)) or 'unknown'}, never trained on)"
                 + (f" and of the real scenes `{args.dlp}` (`dlp`)" if "dlp" in sets else "")
                 + f"; images rendered from each scene's start with look seed {args.camera_seed}.")

    # ------------------------------------------------------------------ planners
    camera = learned_planner(args.weights, top_k=args.top_k, camera_seed=args.camera_seed)
    if not hasattr(camera, "sensor"):
        raise SystemExit(f"{args.weights}: not a camera-mode checkpoint")
    raster = learned_planner(args.raster_weights, top_k=args.top_k)
    if hasattr(raster, "sensor"):
        raise SystemExit(f"{args.raster_weights}: not a raster checkpoint")

    # ------------------------------------------------------------------ perception
    t0 = time.perf_counter()
    suite_scenes = [s for d in LEVELS for s in sets[d]]
    occ_t = camera.planner.occ_threshold
    thresholds = [occ_t] + ([DEFAULT_THRESHOLD] if occ_t != DEFAULT_THRESHOLD else [])
    perception, perception_at = {}, {}  # perception: at the planner's threshold; perception_at[t]: every threshold
    for name, scenes in (("suites", suite_scenes), *((("dlp", sets["dlp"]),) if "dlp" in sets else ())):
        preds, truths = perception_rasters(camera.planner, camera.sensor, scenes)
        for t in thresholds:
            perception_at.setdefault(t, {})[name] = pool_iou(
                preds, truths, camera.planner.bev, scene_ids=[s.id for s in scenes],
                difficulties=[s.difficulty for s in scenes], radius=args.radius, threshold=t)
        perception[name] = perception_at[occ_t][name]
    for name, r in perception.items():
        write_json_atomic(eval_dir / f"camera-perception-{name}.json", r, indent=1)
    o = perception["suites"]["overall"]
    print(f"perception ({time.perf_counter() - t0:.0f} s): OCC IoU {iou_text(o['occ_iou'])}, "
          f"PSD IoU {iou_text(o['psd_iou'])} within ±{args.radius:g} m", flush=True)

    # ------------------------------------------------------------------ planning
    table, per_scene = {}, {}
    for label, planner in ((CAMERA, camera), (RASTER, raster)):
        for name, scenes in sets.items():
            t0 = time.perf_counter()
            result = score(planner, scenes, f"{label}-{name}", eval_dir, args.workers)
            table[(label, name)] = result["overall"]
            per_scene[(label, name)] = result["scenes"]
            print(f"{label} / {name}: success {succ_text(result['scenes'])}, collision "
                  f"{fmt(result['overall']['coll_rate'], '{:.3f}')} ({time.perf_counter() - t0:.0f} s)", flush=True)

    def rates(label: str, names) -> tuple[float | None, float | None, list]:
        rows = [r for n in names for r in per_scene[(label, n)]]
        if not rows:
            return None, None, rows
        return (sum(bool(r["success"]) for r in rows) / len(rows), sum(bool(r["collision"]) for r in rows) / len(rows),
                rows)

    targets = {}
    for name in list(LEVELS) + ["all suites"] + (["dlp"] if "dlp" in sets else []):
        names = LEVELS if name == "all suites" else (name,)
        cs, cc, crows = rates(CAMERA, names)
        rs, rc, rrows = rates(RASTER, names)
        ratio = cs / rs if cs is not None and rs else None
        targets[name] = {"scenes": len(crows), "camera_success": cs, "camera_success_ci": succ_text(crows),
                         "camera_collision": cc, "raster_success": rs, "raster_success_ci": succ_text(rrows),
                         "raster_collision": rc, "ratio": ratio,
                         "ratio_met": None if ratio is None else ratio >= RATIO_TARGET,
                         "collision_met": None if cc is None else cc <= COLL_TARGET}

    # ------------------------------------------------------------------ timing
    timing = {"render_excluded": [], "render_included": [], "render": [], "raster": []}
    timed = sets["normal"][: args.timing_scenes]
    if timed:
        camera.plan(timed[0])  # builds the renderer's ray tables once, untimed
        raster.plan(timed[0])
    for s in timed:
        t0 = time.perf_counter()
        obs = camera.sensor.observe(s)
        t1 = time.perf_counter()
        camera.planner.plan_observation(obs)
        t2 = time.perf_counter()
        camera.plan(s)
        t3 = time.perf_counter()
        raster.plan(s)
        t4 = time.perf_counter()
        timing["render"].append((t1 - t0) * 1000)
        timing["render_excluded"].append((t2 - t1) * 1000)
        timing["render_included"].append((t3 - t2) * 1000)
        timing["raster"].append((t4 - t3) * 1000)
    if timed:
        print(f"plan time ({len(timed)} scenes): render excluded {ms(timing['render_excluded'])}, included "
              f"{ms(timing['render_included'])}", flush=True)

    # ------------------------------------------------------------------ how it was made
    minutes, last_step = train_minutes(run)
    w_step = weights_step(args.weights)
    config = yaml.safe_load(open(run / "config.yaml")) if (run / "config.yaml").exists() else {}
    model_cfg = config.get("model", {})
    data_cfg = config.get("data", {})
    model = camera.planner.model
    n_params = sum(p.numel() for p in model.parameters())
    n_front = sum(p.numel() for p in model.encoder.camera.parameters()) if hasattr(model.encoder, "camera") else 0
    train_dir = Path(data_cfg.get("train_dir", "runs/data/train"))
    val_dir = Path(data_cfg.get("val_dir", "runs/data/val"))
    try:
        ds = dataset_stats(train_dir)
    except Exception as e:  # the card says what it could not read
        ds = {"error": str(e)}
    cams, val_cams = camera_files(train_dir), camera_files(val_dir)
    procs = config.get("processes", 1)
    camera_fields = ", ".join(f"`{k}: {model_cfg[k]}`" for k in ("input_mode", "camera_rig", "camera_backbone",
                                                                 "camera_channels", "camera_features", "camera_merge")
                              if k in model_cfg)

    # ------------------------------------------------------------------ the card
    ok = {True: "met", False: "**not met**", None: "–"}
    lines = ["# Model card: the shipped MultiPark camera-mode checkpoint", "",
             "`multipark/assets/multipark_camera.pt` — the planner of `multipark plan --checkpoint camera`: four "
             "fisheye images in, the network's own OCC and PSD heads as its perception, the plan out "
             "(docs/camera_mode.md). This card is written by `scripts/camera_card.py`; regenerate it, never edit it.",
             "", "## How it was made", "", f"    {args.train_command}", "",
             f"- Config: `multipark/configs/multipark_camera.yaml` ({camera_fields}; "
             f"{config.get('stage1_steps', '?')} teacher-forcing steps + {config.get('stage2_steps', '?')} "
             f"argmax-finetuning steps at global batch {config.get('batch_size', 0) * procs} ({procs} process(es) x "
             f"{config.get('batch_size', '?')}), lr {config.get('lr', '?')}, seed {config.get('seed', '?')}, "
             f"warm start `init_from: {config.get('init_from', '–')}`); {n_params:,} parameters, of which "
             f"{n_front:,} in the camera front end (backbone and IPM merge).",
             f"- Weights scored here: `{shown(args.weights)}`"
             + (f" (step {w_step})" if w_step is not None else "")
             + (f"; the run's log `{run}/train.csv` ends at step {last_step}" if last_step else "") + "."]
    if "error" in ds:
        lines.append(f"- Data: `{train_dir}` could not be read ({ds['error']}).")
    else:
        lines.append(f"- Data: `{train_dir}` ({data_cfg.get('train_dataset', 'dataset_default')}) — {ds['scenes']} "
                     f"generated scenes, {ds['solved']} solved by the expert, {ds['dropped']} dropped; "
                     f"{ds['samples']} samples (full {ds['kinds'].get('full', 0)}, gear-shift starts "
                     f"{ds['kinds'].get('shift', 0)}, along-path starts {ds['kinds'].get('along', 0)}).")
    for extra in data_cfg.get("extra_train", []):  # the supplements trained on beside it, with their images
        try:
            es = dataset_stats(Path(extra["dir"]))
        except Exception as e:  # the card says what it could not read
            lines.append(f"- Supplement: `{extra['dir']}` could not be read ({e}).")
            continue
        ecams = camera_files(Path(extra["dir"]))
        lines.append(f"- Supplement: `{extra['dir']}` ({extra.get('dataset', '?')}) — {es['scenes']} generated scenes, "
                     f"{es['solved']} solved by the expert, {es['dropped']} dropped; {es['samples']} samples"
                     + (f"; camera images {ecams['bytes'] / 1e6:,.0f} MB" if ecams else "") + ".")
    if cams:
        per_k = cams["bytes"] / max(ds.get("samples", 0), 1) * 1000 if "samples" in ds else None
        lines.append(f"- Camera images (`{train_dir}/cameras`, `multipark camera-data`): one image per camera per "
                     f"sample, rendered at the sample's start — {'; '.join(cams['cameras'])}; JPEG quality "
                     f"{cams['quality']}; {cams['bytes'] / 1e6:,.0f} MB on disk"
                     + (f" ({per_k / 1e6:.1f} MB per 1,000 samples)" if per_k else "")
                     + (f"; validation `{val_dir}/cameras` {val_cams['bytes'] / 1e6:,.1f} MB" if val_cams else "")
                     + ".")
    took = (f"not measured here (no training log `train.csv` in `{run}`)" if minutes is None else
            f"{minutes:.1f} min of optimizer steps (`{run}/train.csv`: logged seconds per step x steps; data "
            f"generation and image rendering excluded)")
    lines.append(f"- Training time: {took}, {procs} process(es) of {config.get('num_threads', '?')} thread(s).")
    lines.append("")
    if args.note:
        lines += [args.note, ""]

    lines += ["## Perception", "",
              f"OCC IoU and PSD IoU of the network's heads within ±{args.radius:g} m of the ego (|x| ≤ {args.radius:g} "
              f"m and |y| ≤ {args.radius:g} m in the ego frame of the start): a cell is predicted set at p ≥ "
              f"{occ_t:g}, the camera planner's OCC threshold (the occupancy its beam and selection test)"
              + ("" if occ_t == DEFAULT_THRESHOLD else
                 f", chosen on a tuning set (docs/camera_mode.md); the figures at p ≥ {DEFAULT_THRESHOLD:g} follow")
              + "; the truth is the raster the data engine draws (`multipark.camera.perception.true_rasters`); "
              "`pooled` = sum of intersections / sum of unions over the scenes, `mean` = mean per-scene IoU "
              f"(scenes with an empty union left out). Target: OCC IoU ≥ {OCC_TARGET:.2f}."]
    for t in thresholds:
        lines += ["", *([f"At p ≥ {t:g}:", ""] if len(thresholds) > 1 else []),
                  "| set | scenes | OCC IoU pooled | OCC IoU mean | PSD IoU pooled | PSD IoU mean | OCC target |",
                  "|---|---:|---:|---:|---:|---:|---|"]
        prow = dict(perception_at[t]["suites"]["by_difficulty"])
        prow["all suites"] = perception_at[t]["suites"]["overall"]
        if "dlp" in perception_at[t]:
            prow["dlp"] = perception_at[t]["dlp"]["overall"]
        for name, m in prow.items():
            met = None if m["occ_iou"] is None else m["occ_iou"] >= OCC_TARGET
            lines.append(f"| {name} | {m['scenes']} | {iou_text(m['occ_iou'])} | {iou_text(m['occ_iou_mean'])} | "
                         f"{iou_text(m['psd_iou'])} | {iou_text(m['psd_iou_mean'])} | {ok[met]} |")
    lines += ["", f"Machine: {machine()}. {data_line}", ""]

    lines += ["## Planning in camera mode", "",
              "Each scene's images are rendered from its start (`multipark.planner.camera_sensor.CameraSensor`, "
              "JPEG round trip as in training); the camera planner reads only them and the picked slot "
              f"(beam decoding: {camera.top_k} first-segment queries per gear, then {BEAM.branch} queries per chain, "
              f"{BEAM.width} chains, up to {BEAM.max_segments} "
              f"segments; the safety selection tests the network's own OCC at p ≥ {occ_t:g}). `raster` is the shipped "
              f"raster checkpoint (`{shown(args.raster_weights)}`) as `multipark plan` runs it, on the exact "
              "rasters of the same scenes, in the same run. Both are scored on the true obstacles by `multipark evaluate` "
              "(`multipark.metrics.evaluate.evaluate`). `succ [95 % CI]`: success rate with its Wilson interval. "
              f"Targets: camera / raster success ≥ {RATIO_TARGET:.2f} per difficulty, camera collision rate ≤ "
              f"{COLL_TARGET:.2f}.", "",
              "| set | scenes | camera succ [95 % CI] | camera coll | raster succ [95 % CI] | raster coll | "
              "camera / raster | ratio target | collision target |",
              "|---|---:|---|---:|---|---:|---:|---|---|"]
    for name, t in targets.items():
        lines.append(f"| {name} | {t['scenes']} | {t['camera_success_ci']} | {fmt(t['camera_collision'], '{:.3f}')} | "
                     f"{t['raster_success_ci']} | {fmt(t['raster_collision'], '{:.3f}')} | "
                     f"{fmt(t['ratio'], '{:.2f}')} | {ok[t['ratio_met']]} | {ok[t['collision_met']]} |")
    lines += ["", "All metrics (`multipark evaluate`'s columns):", "",
              "| model | set | succ [95 % CI] | " + " | ".join(c[1] for c in COLS[1:]) + " |",
              "|---|---|---|" + "---:|" * (len(COLS) - 1)]
    for (label, name), m in table.items():
        lines.append(f"| {label} | {name} | {succ_text(per_scene[(label, name)])} | "
                     + " | ".join(fmt(m.get(k), f) for k, _, f in COLS[1:]) + " |")
    for label in (CAMERA, RASTER):
        lines += ["", f"### {label}: success [95 % CI] / collision rate (scenes) by difficulty x slot type", ""]
        lines += cell_table(per_scene, label, ("fixed",))
    lines += ["", f"Machine: {machine()}; planning in {args.workers} process(es) of one thread. {data_line}", ""]

    if timed:
        lines += ["## Plan time", "",
                  f"Batch 1, one thread, the first {len(timed)} normal suite scenes, {camera.top_k} first-segment "
                  f"branches per gear, {camera.decoding} decoding. Camera planner on a rendered observation "
                  f"(render excluded: images, network, beam, selection): {ms(timing['render_excluded'])}; the whole pipeline "
                  f"`plan(scene)` (render included): {ms(timing['render_included'])}; rendering and JPEG round trip "
                  f"alone: {ms(timing['render'])}. The raster planner's whole `plan` on the same scenes: "
                  f"{ms(timing['raster'])}.", "",
                  f"Machine: {machine()}. Data: the first {len(timed)} scenes of `{args.suites}/test-normal.json`; "
                  f"look seed {args.camera_seed}.", ""]

    write_json_atomic(eval_dir / "camera-card.json", {
        "weights": shown(args.weights), "weights_step": w_step, "raster_weights": shown(args.raster_weights),
        "scenes_per_suite": args.scenes,
        "camera_seed": args.camera_seed, "machine": machine(), "radius_m": args.radius,
        "occ_threshold": occ_t,
        "perception": {k: {kk: v for kk, v in r.items() if kk != "scenes"} for k, r in perception.items()},
        "perception_by_threshold": {str(t): {k: {kk: v for kk, v in r.items() if kk != "scenes"} for k, r in at.items()}
                                    for t, at in perception_at.items()},
        "planning": targets, "timing_ms": timing, "train_minutes": minutes, "last_step": last_step,
        "parameters": n_params, "camera_front_end_parameters": n_front}, indent=1)
    write_bytes_atomic(args.out, ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))
    print(f"wrote {args.out}; metrics in {eval_dir}/")


if __name__ == "__main__":
    main()
