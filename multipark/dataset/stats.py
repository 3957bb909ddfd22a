"""Dataset statistics over the shards that exist: solved and dropped scenes, samples, time, size."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

from multipark.dataset.shards import read_manifest, read_shard, shard_path


def dataset_stats(root: str | os.PathLike) -> dict:
    """Totals over the complete shards of a dataset directory."""
    config = read_manifest(root)
    tot = Counter()
    reasons = Counter()
    for k in range(config.num_shards):
        if not shard_path(root, k).exists():
            continue
        st = read_shard(root, k)["stats"]
        tot["shards"] += 1
        tot["bytes"] += shard_path(root, k).stat().st_size
        for key in ("scenes", "solved", "samples"):
            tot[key] += st[key]
        for kind, n in st["kinds"].items():
            tot[f"kind_{kind}"] += n
        tot["expert_seconds"] += st["expert_seconds"]
        for d in st["dropped"]:
            reasons[d["reason"].split(":")[0]] += 1
    return {"shards": tot["shards"], "of_shards": config.num_shards, "scenes": tot["scenes"], "solved": tot["solved"],
            "dropped": tot["scenes"] - tot["solved"], "drop_reasons": dict(reasons), "samples": tot["samples"],
            "kinds": {k: tot[f"kind_{k}"] for k in ("full", "shift", "along")},
            "expert_seconds": round(tot["expert_seconds"], 1), "bytes": tot["bytes"]}


def summarize(root: str | os.PathLike) -> str:
    """A few lines for the terminal."""
    s = dataset_stats(root)
    per_k = s["bytes"] / max(s["samples"], 1)
    lines = [f"{Path(root)}: {s['shards']}/{s['of_shards']} shards, {s['scenes']} scenes, {s['solved']} solved, "
             f"{s['dropped']} dropped, {s['samples']} samples "
             f"(full {s['kinds']['full']}, shift {s['kinds']['shift']}, along {s['kinds']['along']}), "
             f"{s['bytes'] / 1e6:.1f} MB ({per_k:.0f} kB per 1,000 samples)"]
    if s["drop_reasons"]:
        lines.append("dropped: " + ", ".join(f"{r} ({n})" for r, n in sorted(s["drop_reasons"].items())))
    return "\n".join(lines)
