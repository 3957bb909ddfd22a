"""Evaluate a trained run on the fixed test suites and the DLP scenes, and write the model card.

    python scripts/model_card.py --run runs/multipark --weights multipark/assets/multipark_default.pt \
        --suites runs/suites --fresh runs/fresh --dlp ../shared/data/dlp_dev.json \
        --perception-errors perception_errors --workers 2 --note "..." --out multipark/assets/MODEL_CARD.md

(the shipped card: the default config's weights, with the test-time perception errors row; its note
says how the weights relate to the command; ``runs/fresh``: ``multipark scenes --difficulty D --type
mixed --count 200 --seed S --out runs/fresh/test-D.json`` for each difficulty, with a seed no earlier
card looked at; the card names the folder). ``--compare CKPT --compare-label L`` scores a second
checkpoint beside the shipped one.

``--fresh`` names a second folder of ``test-*.json`` suites drawn with another seed (``multipark
scenes --type mixed --seed S``), scored like the fixed ones, so that a figure tuned to the fixed
suites would show. Every success rate comes with its 95 % Wilson interval, and the shipped
planner's success and collision are broken down by difficulty x slot type (nine cells) for both
decodings.

Scores the shipped weights (beam decoding as ``multipark plan`` runs it; the paper's rollout with and
without the candidate selection) and a comparison checkpoint (e.g. the run's ``stage1.pt``, teacher
forcing only; beam and rollout) with
``multipark plan`` + ``multipark evaluate`` semantics, times inference (batch 1, one thread: the
whole ``plan`` per scene, and the network alone), and writes the card with the training command,
data size, training time and the metrics. Metrics JSONs go to ``RUN/eval/``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from multipark.benchmark.report import cpu_model
from multipark.dataset.stats import dataset_stats
from multipark.io.atomic import write_bytes_atomic, write_json_atomic
from multipark.io.scene_io import read_scenes
from multipark.metrics.evaluate import evaluate
from multipark.metrics.interval import rate_text
from multipark.plan import PlanFile
from multipark.planner.beam import BeamConfig
from multipark.planner.learned import LearnedPlanner
from multipark.planner.run import plan_scenes
from multipark.scenes.levels import GENERATED_SLOT_TYPES as SLOT_TYPES
from multipark.training.perception_noise import load_noise_config

BEAM = BeamConfig()  # the sizes `multipark plan` uses by default (its first_branch is the planner's top_k)

COLS = [("succ_rate", "succ", "{:.3f}"), ("coll_rate", "coll rate", "{:.3f}"), ("coll_prop", "coll prop", "{:.4f}"),
        ("long_offset", "long [m]", "{:.3f}"), ("lat_offset", "lat [m]", "{:.3f}"),
        ("orie_offset_deg", "orie [deg]", "{:.2f}"), ("cover_rate", "cover", "{:.3f}"),
        ("no_plan_rate", "no plan", "{:.3f}"), ("gear_shifts", "gear shifts", "{:.2f}")]


def fmt(v, f):
    return "–" if v is None else f.format(v)


LEVELS = ("normal", "complex", "extreme")


def score(planner: LearnedPlanner, scenes, name: str, out: Path, workers: int, reuse_after: Path | None = None) -> dict:
    """The ``evaluate`` result of ``planner`` on ``scenes`` (also written to ``out/name.json``).

    ``reuse_after``: a file (the weights); ``out/name.json`` written after it for the same scenes by a planner
    of the same settings is read back instead of planning again (``--reuse-evals``: the card's text changed,
    not the planner)."""
    path = out / f"{name}.json"
    settings = {"top_k": planner.top_k, "decoding": planner.decoding, "selection": planner.selection}
    if reuse_after is not None and path.exists() and path.stat().st_mtime > reuse_after.stat().st_mtime:
        old = json.loads(path.read_text())
        # a file without the settings was written when every decoding took 4 first-segment branches
        made = old.get("card_planner", {**settings, "top_k": 4})
        if [r.get("scene_id") for r in old.get("scenes", [])] == [sc.id for sc in scenes] and made == settings:
            return old
    plans = plan_scenes(planner, scenes, workers=workers, progress=False)
    result = evaluate(scenes, PlanFile(planner="multipark", plans=plans), progress=False)
    result["card_planner"] = settings
    write_json_atomic(out / f"{name}.json", result, indent=1)
    return result


def succ_text(rows: list[dict]) -> str:
    """Success rate of per-scene rows with its 95 % interval."""
    return rate_text(sum(bool(r["success"]) for r in rows), len(rows))


def cell_table(results: dict, label: str, sets: tuple[str, ...]) -> list[str]:
    """Markdown: success [95 % CI] / collision rate (n) per difficulty x slot type of one model."""
    lines = ["| set | difficulty | " + " | ".join(SLOT_TYPES) + " | all |", "|---|---|" + "---|" * (len(SLOT_TYPES) + 1)]
    for group in sets:
        for level in LEVELS:
            rows = results.get((label, f"{group}-{level}" if group != "fixed" else level))
            if rows is None:
                continue
            cells = []
            for t in SLOT_TYPES + ("all",):
                sel = [r for r in rows if t == "all" or r.get("slot_type") == t]
                coll = sum(bool(r["collision"]) for r in sel) / len(sel) if sel else float("nan")
                cells.append(f"{succ_text(sel)} / {coll:.2f} ({len(sel)})" if sel else "–")
            lines.append(f"| {group} | {level} | " + " | ".join(cells) + " |")
    return lines


def time_network(planner: LearnedPlanner, scenes, repeats: int = 1) -> list[float]:
    feats = [planner.features(s) for s in scenes]
    times = []
    with torch.no_grad():
        for f in feats:
            for _ in range(repeats):
                t0 = time.perf_counter()
                planner.model.generate(f["bev"], f["target_pose"], top_k=planner.top_k)
                times.append((time.perf_counter() - t0) * 1000)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True)
    ap.add_argument("--weights", required=True)
    ap.add_argument("--suites", required=True)
    ap.add_argument("--fresh", default="", help="a folder of test-*.json suites with a seed never looked at")
    ap.add_argument("--dlp", default="")
    ap.add_argument("--workers", type=int, default=2, help="planning processes (one thread each)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--compare", default="", help="another checkpoint to score beside the shipped one")
    ap.add_argument("--compare-label", default="compare")
    ap.add_argument("--top-k", type=int, default=None,
                    help="first-segment branches per gear (default: each decoding's, as `multipark plan`)")
    ap.add_argument("--perception-errors", default="",
                    help="also score the shipped planner on rasters with these test-time perception errors "
                         "(a noise config, e.g. perception_errors: multipark/configs/perception_errors.yaml)")
    ap.add_argument("--reuse-evals", action="store_true",
                    help="read back RUN/eval/*.json written after the weights for the same scenes instead of planning "
                         "again (when only the card's text changed; the plan timing is measured again)")
    ap.add_argument("--note", default="", help="a paragraph on how the shipped weights relate to the command")
    ap.add_argument("--train-command", default="multipark train --config multipark_cpu --out runs/multipark "
                                                "--export multipark/assets/multipark_default.pt")
    args = ap.parse_args()
    torch.set_num_threads(1)
    run = Path(args.run)
    (run / "eval").mkdir(exist_ok=True)
    sets = {d: read_scenes(Path(args.suites) / f"test-{d}.json") for d in LEVELS}
    if args.fresh:
        sets.update({f"fresh-{d}": read_scenes(Path(args.fresh) / f"test-{d}.json") for d in LEVELS})
    if args.dlp and Path(args.dlp).exists():
        sets["dlp"] = read_scenes(args.dlp)
    # (label, file tag, checkpoint, decoding, selection): the shipped planner as `multipark plan` runs
    # it (beam decoding), the same weights with the paper's rollout (with and without the safety
    # selection: the latter is the network's own choice), and the comparison checkpoint both ways
    w = Path(args.weights)
    errors = load_noise_config(args.perception_errors) if args.perception_errors else None
    models = [("shipped", "shipped", w, "beam", "safety", None),
              ("shipped, rollout", "shipped-rollout", w, "rollout", "safety", None),
              ("shipped, rollout, best score", "shipped-score", w, "rollout", "score", None)]
    if errors is not None:
        models += [("shipped, perception errors", "shipped-perr", w, "beam", "safety", errors)]
    if args.compare:
        models += [(args.compare_label, "compare", Path(args.compare), "beam", "safety", None),
                   (f"{args.compare_label}, rollout", "compare-rollout", Path(args.compare), "rollout", "safety",
                    None)]
    table = {}
    per_scene = {}
    timing = {}
    branches = {}  # tag -> first-segment branches per gear as planned
    for label, tag, ckpt, decoding, selection, perception in models:
        planner = LearnedPlanner(ckpt, top_k=args.top_k, selection=selection, decoding=decoding,
                                 perception_errors=perception)
        branches[tag] = planner.top_k
        for name, scenes in sets.items():
            result = score(planner, scenes, f"{tag}-{name}", run / "eval", args.workers,
                           reuse_after=ckpt if args.reuse_evals else None)
            table[(label, name)] = result["overall"]
            per_scene[(label, name)] = result["scenes"]
            print(f"{label} / {name}: success {succ_text(result['scenes'])}", flush=True)
        if tag in ("shipped", "shipped-rollout"):
            plan_ms = []
            for s in sets["normal"][:100]:
                t0 = time.perf_counter()
                planner.plan(s)
                plan_ms.append((time.perf_counter() - t0) * 1000)
            timing[tag] = plan_ms
            if tag == "shipped-rollout":
                timing["network"] = time_network(planner, sets["normal"][:100])

    # training time and data size
    rows = list(csv.DictReader(open(run / "train.csv")))
    steps = [int(r["step"]) for r in rows]
    sec = [float(r["sec_per_step"]) for r in rows]
    train_s = float(sum(s * (b - a) for s, a, b in zip(sec[1:], steps[:-1], steps[1:])) + sec[0] * steps[0])
    stage = [int(float(r["stage"])) for r in rows]
    stage_min = {k: (sum(s * (b - a) for s, a, b, g in zip(sec[1:], steps[:-1], steps[1:], stage[1:]) if g == k)
                     + (sec[0] * steps[0] if stage[0] == k else 0.0)) / 60 for k in (1, 2)}
    config = yaml.safe_load(open(run / "config.yaml"))
    sources = [(config["data"]["train_dir"], config["data"].get("train_dataset", "dataset_default"))] + [
        (e["dir"], e["dataset"]) for e in config["data"].get("extra_train", [])]
    data_lines = []
    for folder, recipe in sources:
        ds = dataset_stats(folder)
        seed = json.load(open(Path(folder) / "dataset.json"))["config"]["seed"]
        data_lines.append(
            f"- Data: `multipark/configs/{Path(recipe).stem}.yaml` (`{folder}`) — {ds['scenes']} generated scenes "
            f"(seed {seed}), {ds['solved']} solved by the expert, {ds['dropped']} dropped {ds['drop_reasons'] or ''}; "
            f"{ds['samples']} samples (full {ds['kinds']['full']}, gear-shift starts {ds['kinds']['shift']}, "
            f"along-path starts {ds['kinds']['along']}).")
    n_params = sum(p.numel() for p in LearnedPlanner(Path(args.weights)).model.parameters())

    lines = ["# Model card: the shipped MultiPark checkpoint", "",
             "`multipark/assets/multipark_default.pt` — the planner `multipark plan` uses without `--checkpoint`.",
             "This card is written by `scripts/model_card.py`; regenerate it, never edit it.", "",
             "## How it was made", "", f"    {args.train_command}", "",
             f"- Config: `multipark/configs/multipark_cpu.yaml` ({config['stage1_steps']} teacher-forcing steps + "
             f"{config['stage2_steps']} argmax-finetuning steps at global batch "
             f"{config['batch_size'] * config.get('processes', 1)} ({config.get('processes', 1)} process(es) x "
             f"{config['batch_size']}), seed "
             f"{config['seed']}); {n_params:,} parameters.", *data_lines,
             f"- Training time: {train_s / 60:.1f} min of optimizer steps (data generation excluded; the run's "
             f"train.csv, on the machine it trained on: this card's is {cpu_model()}, {os.cpu_count()} cores); "
             f"training: {config.get('processes', 1)} process(es) of {config['num_threads']} thread(s); stage 1 "
             f"{stage_min[1]:.1f} min, stage 2 {stage_min[2]:.1f} min.", ""] + ([args.note, ""] if args.note else []) + [
             "## Metrics", "",
             "Fixed test suites (`multipark suites`, 200 scenes per difficulty, seed 1001, mixed slot types, never "
             "trained on) and the 125 real Dragon Lake Parking scenes (`dlp`), scored by `multipark evaluate` "
             "(DESIGN.md §3). Rates are fractions of all scenes. `shipped` is the planner as `multipark plan` "
             f"runs it: safety-guided beam decoding (multipark/planner/beam.py: {branches['shipped']} first-segment "
             f"queries per gear, then {BEAM.branch} queries tried per chain at every later segment, the {BEAM.width} chains of a scene that stay clear of the OCC raster the "
             f"network saw kept first, most probable first, up to {BEAM.max_segments} segments per chain"
             + (f"; a scene left without a safe, clear path to the target is searched again with {BEAM.retry_width} "
                f"chains, {BEAM.retry_branch} queries each and up to {BEAM.retry_segments} segments"
                if BEAM.retry_width is not None else "") + "), the "
             "candidates "
             "then ranked by safety and quality (multipark/planner/selection.py). `rollout` rows decode with the "
             "paper's argmax rollout instead (`--decoding rollout`) and rank its candidates the same way; "
             "`rollout, best score` takes the network's highest-scoring chain (`--decoding rollout --selection "
             "score`): the network alone, nothing checked."
             + (" `perception errors` rows plan as `shipped` on rasters corrupted as a perception stack would "
                f"deliver them (`multipark plan --perception-errors {args.perception_errors}`: "
                + ", ".join(f"{k} {v}" for k, v in errors.to_dict().items() if k != "enabled")
                + "; per scene from seed 0 and the scene id), scored against the true scene."
                if errors is not None else ""), "",
             "`fresh-*` sets are suites drawn with another seed"
             + (f" (`{args.fresh}`)" if args.fresh else "") + ", looked at only for this card. "
             "`succ [95 % CI]` is the success rate with its Wilson interval: with 100–200 scenes a set, "
             "rates closer than the intervals' half-widths (about 5–7 points) are not separable.", "",
             "| model | set | succ [95 % CI] | " + " | ".join(c[1] for c in COLS[1:]) + " |",
             "|---|---|---|" + "---:|" * (len(COLS) - 1)]
    for (label, name), m in table.items():
        lines.append(f"| {label} | {name} | {succ_text(per_scene[(label, name)])} | "
                     + " | ".join(fmt(m.get(k), f) for k, _, f in COLS[1:]) + " |")
    groups = ("fixed",) + (("fresh",) if args.fresh else ())
    for label in ("shipped", "shipped, rollout") + (("shipped, perception errors",) if errors is not None else ()):
        lines += ["", f"### {label}: success [95 % CI] / collision rate (scenes) by difficulty x slot type", ""]
        lines += cell_table(per_scene, label, groups)
    if timing:
        b, r, n = (np.array(timing[k]) for k in ("shipped", "shipped-rollout", "network"))

        def ms(x):
            return f"median {np.median(x):.1f} ms, p95 {np.percentile(x, 95):.1f} ms"

        lines += ["", "## Inference", "",
                  f"Batch 1, one thread, {len(b)} normal test scenes. "
                  f"Whole `plan` (rasterise, network, path conversion, candidate selection) with beam decoding "
                  f"({branches['shipped']} first-segment branches per gear) {ms(b)}; with the rollout "
                  f"({2 * branches['shipped-rollout']} candidates) {ms(r)}; the network's rollout alone "
                  f"{ms(n)}. Machine: {cpu_model()}, {os.cpu_count()} cores, {platform.platform()}."]
    write_bytes_atomic(args.out, ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    main()
