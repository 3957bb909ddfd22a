"""Runs that differ only in stage 2 share one stage 1.

Stage 1 (teacher forcing) reads none of the fields in :data:`STAGE2_ONLY`: the outcome loss and its
weights, the weight of the imitation terms in stage 2, the stage-2 step count and learning rate
(the stage-1 schedule depends on ``stage1_steps``, ``warmup_steps`` and ``min_lr_ratio`` only:
:mod:`multipark.training.schedule`). Two MultiPark runs whose configs differ in those fields alone
therefore take the very same stage-1 steps — same batches, noise, dropout and weights — and the
second may start its stage 2 from the first one's ``stage1.pt``, which holds the whole training
state at the stage boundary (weights, optimizer, schedule, every random generator), as a resume
does. The ablations of the paper's Tables III and IV (which modalities the outcome loss sees,
"w/o imitation", "w/o endpoint") are such runs: they cost a stage 2 each instead of a whole run.

Only MultiPark's own criterion is known to leave those fields out of stage 1
(:class:`~multipark.model.criterion.MultiParkCriterion` weighs the imitation terms by
``imitation_weight`` in stage 2 only and computes the outcome terms in stage 2 only); the baselines'
criteria are not shared. ``tests/test_stage1_share.py`` checks that a run started this way ends
with the same weights as the run trained from step 0.
"""

from __future__ import annotations

import csv
import io
import shutil
from pathlib import Path

from multipark.io.atomic import write_bytes_atomic, write_json_atomic
from multipark.io.errors import InputError
from multipark.training.config import TrainConfig
from multipark.training.resume import FREE_FIELDS, config_differences
from multipark.training.schedule import lr_multiplier

# dotted config fields that no stage-1 step reads
STAGE2_ONLY = frozenset({
    "stage2_steps", "stage2_lr", "stage2_min_segments",
    "loss.imitation_weight", "loss.outcome_weight", "loss.w_endpoint", "loss.w_collision",
    "loss.endpoint_heading_weight", "loss.endpoint_delta", "loss.collision_per_pose",
    "loss.outcome_modalities", "loss.rollout_top_k", "loss.collision_margin",
})  # (loss.esdf_* would be too, but the validation's collision figures of stage 1 read them)
SHARING_METHODS = frozenset({"multipark"})  # methods whose criterion is known to keep to STAGE2_ONLY
SOURCE_FILE = "stage1_source.json"  # written into a run folder whose stage 1 came from another run


def stage1_differences(a: TrainConfig, b: TrainConfig) -> list[str]:
    """The dotted fields in which configs ``a`` and ``b`` differ that a stage-1 step reads."""
    diff = config_differences(a.to_dict(), b.to_dict(), FREE_FIELDS + ("num_workers",))
    return [d for d in diff if d not in STAGE2_ONLY]


def shares_stage1(a: TrainConfig, b: TrainConfig) -> bool:
    """Whether runs of configs ``a`` and ``b`` take the same stage-1 steps and both have a stage 2."""
    if a.model.method not in SHARING_METHODS or b.model.method not in SHARING_METHODS:
        return False
    if a.stage2_steps <= 0 or b.stage2_steps <= 0:
        return False
    return not stage1_differences(a, b)


def start_from_stage1(source: str | Path, config: TrainConfig, out_dir: str | Path, name: str = "") -> int:
    """Make ``out_dir`` a run of ``config`` that has done its stage 1, taken from the run folder ``source``.

    Writes ``out_dir/last.pt`` (``source/stage1.pt`` with ``config`` recorded in it, so that training
    ``config`` into ``out_dir`` with ``resume=True`` goes on with stage 2), ``out_dir/stage1.pt`` (the
    same), the source's ``train.csv`` and ``val.csv`` up to the stage boundary, and
    :data:`SOURCE_FILE` naming the source.

    Args:
        source: the finished (or at least past stage 1) run folder whose ``stage1.pt`` is taken.
        config: the config of the run to start.
        out_dir: its folder (created; must hold no ``last.pt`` yet).
        name: the source run's name, for the record.

    Returns:
        The step the run starts at (``config.stage1_steps``).

    Raises:
        InputError: the source has no ``stage1.pt``, it was written by a config that does not share
            stage 1 with ``config`` (the message names the differing fields), or ``out_dir`` already
            holds a run.
    """
    import torch

    from multipark.training.checkpoint import load_checkpoint
    from multipark.training.logger import truncate_log

    source, out_dir = Path(source), Path(out_dir)
    ckpt = source / "stage1.pt"
    if not ckpt.exists():
        raise InputError("holds no stage1.pt (the run has not finished its stage 1)", file=str(source))
    if (out_dir / "last.pt").exists():
        raise InputError("already holds a run (last.pt): its stage 1 cannot be replaced", file=str(out_dir))
    state = load_checkpoint(ckpt)
    recorded = TrainConfig.from_dict(state["config"])
    if not shares_stage1(recorded, config):
        diff = stage1_differences(recorded, config)
        raise InputError(f"was trained with another stage 1 ({', '.join(diff[:8]) or 'no stage 2 or another method'}"
                         " differ)", file=str(ckpt))
    if int(state["step"]) != config.stage1_steps:
        raise InputError(f"holds step {state['step']}, not the end of stage 1 ({config.stage1_steps})", file=str(ckpt))
    state["config"] = config.to_dict()
    # the last stage-1 step left the source's first stage-2 learning rate in the optimizer: this run's instead
    lr = config.lr * lr_multiplier(config, config.stage1_steps)
    for group in state["optimizer"]["param_groups"]:
        group["lr"] = lr
    if "_last_lr" in state["scheduler"]:
        state["scheduler"]["_last_lr"] = [lr] * len(state["scheduler"]["_last_lr"])
    out_dir.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    torch.save(state, buf)
    write_bytes_atomic(out_dir / "stage1.pt", buf.getvalue())
    for log in ("train.csv", "val.csv"):
        if (source / log).exists():
            shutil.copyfile(source / log, out_dir / log)
            truncate_log(out_dir / log, config.stage1_steps)
    _relabel_last_lr(out_dir / "train.csv", config.stage1_steps, lr)
    write_json_atomic(out_dir / SOURCE_FILE, {"run": name, "folder": str(source), "step": config.stage1_steps},
                      indent=1)
    shutil.copyfile(out_dir / "stage1.pt", out_dir / ".last.pt.tmp")
    (out_dir / ".last.pt.tmp").replace(out_dir / "last.pt")  # last: the run exists once this is there
    return config.stage1_steps


def _relabel_last_lr(path: Path, step: int, lr: float) -> None:
    """A log row's ``lr`` is the rate after its step: at the stage boundary that is this run's stage-2 rate."""
    if not path.exists():
        return
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows or "lr" not in rows[0]:
        return
    col = rows[0].index("lr")
    for r in rows[1:]:
        if r and int(float(r[0])) == step:
            r[col] = repr(lr)
    with path.open("w", newline="") as f:
        csv.writer(f).writerows(rows)


def stage1_source(run_dir: str | Path) -> dict | None:
    """The record of the run a run folder took its stage 1 from (``run``, ``folder``, ``step``), or ``None``
    when its stage 1 is its own (or the record is unreadable)."""
    from multipark.io.atomic import read_json_record

    return read_json_record(Path(run_dir) / SOURCE_FILE)


def shared_stage1_step(run_dir: str | Path) -> int:
    """The step up to which a run folder's steps were taken by another run (0 when its stage 1 is its own)."""
    record = stage1_source(run_dir) or {}
    try:
        return int(record.get("step", 0))
    except (TypeError, ValueError):
        return 0

