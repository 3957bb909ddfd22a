"""Training throughput: samples per second of stage 1 and stage 2, and the validation loss after equal samples.

Each *variant* is a code tree and a set of config overrides on a base training config
(``multipark_cpu`` by default): ``LABEL[@TREE][:KEY=VALUE,KEY=VALUE]`` with dotted keys
(``procs=N`` runs N data-parallel processes under ``torch.distributed.run``; the samples per
step are then ``batch_size × N``; without it a variant runs as many as its config's
``processes``, each with ``--threads / N`` torch threads unless ``num_threads`` is given), e.g.

    python benchmarks/bench_train.py --variant main@/tmp/mp-main --variant new:model.fast_attention=true \\
        --steps1 120 --steps2 30 --seeds 0,1 --out docs/benchmarks/train.md

``TREE`` is a checkout of the project (``git worktree add /tmp/mp-main main``) whose package
the variant imports (``PYTHONPATH``; its ``ShardDataset`` must read this checkout's shards); without
it the variant runs this checkout. Every variant
trains from scratch in its own process, on the same data (a small dataset built once by this
checkout, seed 900, and a validation set), with the same threads, for ``--steps1`` stage-1 and
``--steps2`` stage-2 steps at the config's batch size. Reported per variant and seed:

- samples/s of each stage, from the logged seconds per step, leaving out each stage's first
  logging interval (warm-up, and the validation run at the stage switch);
- the validation loss (the teacher-forcing loss on the validation set, ``val_loss``) after
  stage 1 and after stage 2, i.e. after the same number of samples for every variant of the
  same batch size.

Run-to-run noise: the seeds of one variant differ only in initialisation, batch order and
noise; the spread of their validation losses is the noise against which two variants'
losses are compared (the table gives mean and half-range). Speed ratios are against the first
variant.
"""

from __future__ import annotations

import argparse
import csv
import inspect
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from multipark.allocator import MMAP_THRESHOLD, TRIM_THRESHOLD  # noqa: E402


def parse_variant(text: str) -> dict:
    """``LABEL[@TREE][:KEY=VALUE,...]`` -> ``{"label", "tree", "overrides"}``."""
    head, _, over = text.partition(":")
    label, _, tree = head.partition("@")
    overrides, procs = {}, None
    for item in filter(None, over.split(",")):
        key, eq, value = item.partition("=")
        if not eq:
            raise SystemExit(f"bench_train: override {item!r} of variant {label!r} is not KEY=VALUE")
        import yaml

        if key.strip() == "procs":
            procs = int(value)
            continue
        overrides[key.strip()] = yaml.safe_load(value)
    return {"label": label, "tree": tree or None, "overrides": overrides, "procs": procs}


def set_dotted(d: dict, key: str, value) -> None:
    parts = key.split(".")
    for p in parts[:-1]:
        d = d.setdefault(p, {})
    d[parts[-1]] = value


# ---------------------------------------------------------------------------------------------- worker
def worker(args) -> None:
    """One training run (in the variant's code tree); writes ``result.json`` into ``--run-dir``."""
    import torch

    from multipark.data.features import bev_config_of
    from multipark.dataset.torch_dataset import ShardDataset
    from multipark.training.config import TrainConfig, load_config
    from multipark.training.train_loop import train

    d = load_config(args.config).to_dict()
    d.update(stage1_steps=args.steps1, stage2_steps=args.steps2, seed=args.seed, num_threads=args.threads,
             progress=False, val_every=args.steps1, val_max_samples=0, ckpt_every=10**6, log_every=args.log_every)
    d["data"].update(train_dir=str(Path(args.data) / "train"), val_dir=str(Path(args.data) / "val"),
                     train_dataset=str(Path(args.data) / "recipe.yaml"), val_scenes=args.val_scenes, workers=2)
    for k, v in json.loads(args.overrides).items():  # the variant's settings win
        set_dotted(d, k, v)
    config = TrainConfig.from_dict(d)
    torch.set_num_threads(config.num_threads)
    m = config.model
    opts = dict(bev=bev_config_of(m), max_segments=m.n_segments, pieces=m.n_pieces, max_points=config.data.max_points)
    params = inspect.signature(ShardDataset).parameters
    extra = {}
    if "cache" in params:  # as `multipark train` opens it
        extra["cache"] = True
    if "cache_dir" in params:  # items on disk, shared by the processes: a fresh folder per run, so every run starts cold
        extra["cache_dir"] = str(Path(args.run_dir) / "items")
    train_set = ShardDataset(config.data.train_dir, kinds=config.data.kinds, **opts, **extra)  # built by the driver
    val_set = ShardDataset(config.data.val_dir, kinds=("full",), **opts)
    run = Path(args.run_dir)
    t0 = time.perf_counter()
    train(config, train_set, val_set, run)
    wall = time.perf_counter() - t0
    rows = list(csv.DictReader((run / "train.csv").open()))
    val = list(csv.DictReader((run / "val.csv").open()))
    if int(os.environ.get("RANK", "0")) != 0:
        return
    world = int(os.environ.get("WORLD_SIZE", "1"))
    out = {"batch_size": config.batch_size * world, "wall_s": wall, "train_items": len(train_set), "procs": world}
    for stage in (1, 2):
        sec = [float(r["sec_per_step"]) for r in rows if int(float(r["stage"])) == stage][1:]
        out[f"stage{stage}_sec_per_step"] = sum(sec) / len(sec) if sec else None
    for r in val:
        key = "val_loss_stage1" if int(float(r["step"])) == args.steps1 else "val_loss_stage2"
        out[key] = float(r["val_loss"])
    (run / "result.json").write_text(json.dumps(out, indent=1))


# ---------------------------------------------------------------------------------------------- driver
def build_data(data: Path, scenes: int, val_scenes: int) -> None:
    """The benchmark's training data (this checkout's engine), built once."""
    import yaml

    from multipark.dataset.config import DatasetConfig
    from multipark.dataset.engine import build_dataset
    from multipark.dataset.splits import VAL_SEED

    data.mkdir(parents=True, exist_ok=True)
    base = DatasetConfig.from_yaml(str(ROOT / "multipark" / "configs" / "dataset_default.yaml")).to_dict()
    # without the far starts, so that trees from before them read the shards
    recipe = {k: v for k, v in {**base, "scenes": scenes, "seed": 900}.items() if not k.startswith("far_start")}
    (data / "recipe.yaml").write_text(yaml.safe_dump({"dataset": recipe}))
    build_dataset(data / "train", DatasetConfig(**recipe), workers=2)
    val = {**recipe, "scenes": val_scenes, "seed": VAL_SEED, "shift_starts": False, "along_starts": 0}
    build_dataset(data / "val", DatasetConfig(**val), workers=2, validation=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--variant", action="append", required=True, help="LABEL[@TREE][:KEY=VALUE,...] (repeatable)")
    p.add_argument("--config", default="multipark_cpu", help="base training config (default: multipark_cpu)")
    p.add_argument("--steps1", type=int, default=120, help="stage-1 steps per run (default: 120)")
    p.add_argument("--steps2", type=int, default=30, help="stage-2 steps per run (default: 30)")
    p.add_argument("--seeds", default="0,1", help="seeds per variant, comma-separated (default: 0,1)")
    p.add_argument("--threads", type=int, default=2, help="torch threads per process unless a variant sets num_threads (default: 2)")
    p.add_argument("--log-every", type=int, default=10, help="steps per timing row (default: 10)")
    p.add_argument("--scenes", type=int, default=300, help="training scenes of the benchmark data (default: 300)")
    p.add_argument("--val-scenes", type=int, default=60, help="validation scenes (default: 60)")
    p.add_argument("--work", default="runs/bench_train", help="data and run folders (default: runs/bench_train)")
    p.add_argument("--out", help="also write the Markdown report here")
    # worker mode (internal)
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--overrides", default="{}", help=argparse.SUPPRESS)
    p.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--data", help=argparse.SUPPRESS)
    p.add_argument("--run-dir", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        worker(args)
        return

    work = Path(args.work).absolute()
    data = work / "data"
    build_data(data, args.scenes, args.val_scenes)
    variants = [parse_variant(v) for v in args.variant]
    seeds = [int(s) for s in args.seeds.split(",")]
    results: dict[str, list[dict]] = {}
    for v in variants:
        env = dict(os.environ)
        tree = Path(v["tree"]).absolute() if v["tree"] else ROOT
        if v["procs"] is None:
            v["procs"] = int(v["overrides"].get("processes", _config_processes(tree, args.config)))
        threads = args.threads if "num_threads" in v["overrides"] else max(1, args.threads // v["procs"])
        env["PYTHONPATH"] = str(tree)
        # glibc's allocator as `multipark train` sets it, through the environment for trees without that module too
        env.setdefault("MALLOC_MMAP_THRESHOLD_", str(MMAP_THRESHOLD))
        env.setdefault("MALLOC_TRIM_THRESHOLD_", str(TRIM_THRESHOLD))
        for seed in seeds:
            run_dir = work / "runs" / f"{v['label']}-seed{seed}"
            if run_dir.exists():
                import shutil

                shutil.rmtree(run_dir)
            launch = [sys.executable] if v["procs"] == 1 else [
                sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={v['procs']}"]
            cmd = launch + [str(Path(__file__).resolve()), "--worker", "--config", args.config,
                   "--overrides", json.dumps(v["overrides"]), "--seed", str(seed), "--data", str(data),
                   "--run-dir", str(run_dir), "--steps1", str(args.steps1), "--steps2", str(args.steps2),
                   "--threads", str(threads), "--log-every", str(args.log_every),
                   "--val-scenes", str(args.val_scenes), "--variant", v["label"]]
            print(f"bench_train: {v['label']} seed {seed} ({tree})", flush=True)
            subprocess.run(cmd, env=env, check=True, cwd=tree)
            results.setdefault(v["label"], []).append(json.loads((run_dir / "result.json").read_text()))
    report = render(args, variants, seeds, results)
    print(report)
    if args.out:
        Path(args.out).write_text(report)


def _config_processes(tree: Path, config: str) -> int:
    """The ``processes`` of ``config`` in the code tree ``tree`` (1 where the tree's config has none)."""
    from multipark.training.config import read_config_mapping

    path = Path(config)
    if not path.suffix:
        path = tree / "multipark" / "configs" / f"{config}.yaml"
    return int(read_config_mapping(path).get("processes", 1))


def _mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else float("nan")


def _spread(xs):
    xs = [x for x in xs if x is not None]
    return (max(xs) - min(xs)) / 2 if len(xs) > 1 else float("nan")


def render(args, variants, seeds, results) -> str:
    import torch
    from machine import cpu_name

    first = variants[0]["label"]
    base_rate = {s: _mean([r["batch_size"] / r[f"stage{s}_sec_per_step"] for r in results[first]
                           if r[f"stage{s}_sec_per_step"]]) for s in (1, 2)}
    lines = [
        "# Training throughput",
        "",
        f"Command: `python benchmarks/bench_train.py {' '.join(sys.argv[1:])}`",
        "",
        f"- Machine: {cpu_name()}, {os.cpu_count()} cores, {args.threads} torch threads, Python "
        f"{platform.python_version()}, torch {torch.__version__}.",
        f"- Data: {args.scenes} generated training scenes (dataset_default mix, seed 900) and {args.val_scenes} "
        f"validation scenes; base config `{args.config}`; {args.steps1} stage-1 and {args.steps2} stage-2 steps per "
        f"run; seeds {', '.join(map(str, seeds))}.",
        "- samples/s: the config's batch size over the mean logged seconds per step (each stage's first "
        f"{args.log_every}-step interval left out). Validation loss: the teacher-forcing loss on the validation "
        "set, mean ± half-range over the seeds (the half-range is the run-to-run noise).",
        "",
        "| variant | code | overrides | stage 1 samples/s | × | stage 2 samples/s | × | val loss after stage 1 | "
        "val loss after stage 2 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for v in variants:
        rs = results[v["label"]]
        rate = {s: _mean([r["batch_size"] / r[f"stage{s}_sec_per_step"] for r in rs if r[f"stage{s}_sec_per_step"]])
                for s in (1, 2)}
        l1 = [r.get("val_loss_stage1") for r in rs]
        l2 = [r.get("val_loss_stage2") for r in rs]
        over = ", ".join([f"`{k}={json.dumps(val)}`" for k, val in v["overrides"].items()]
                         + ([f"`procs={v['procs']}`"] if v["procs"] > 1 else [])) or "—"
        lines.append(f"| {v['label']} | {v['tree'] or 'this checkout'} | {over} | {rate[1]:.1f} | "
                     f"{rate[1] / base_rate[1]:.2f} | {rate[2]:.1f} | {rate[2] / base_rate[2]:.2f} | "
                     f"{_mean(l1):.4f} ± {_spread(l1):.4f} | {_mean(l2):.4f} ± {_spread(l2):.4f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
