"""Whether a run folder may be resumed with a given config.

A run resumes only with the config it was started with: every field must match the recorded
one except those that change neither the batches nor the weights (:data:`FREE_FIELDS`) and
``init_from``, which only starts a run (:data:`RESUME_FREE`). With
``extend=True`` the step counts may also change, so a finished or stopped run can be trained
further, as long as the steps already done keep their meaning (a run past stage 1 keeps its
``stage1_steps``; a run in stage 1 may not end stage 1 before the step it has reached).
"""

from __future__ import annotations

from pathlib import Path

from multipark.io.errors import InputError
from multipark.training.config import TrainConfig

FREE_FIELDS = ("num_threads", "progress", "stop_at_step", "ckpt_every", "log_every")
# read only when a run starts: a resumed run takes its weights from last.pt, so the file that warm-started it may
# have moved (a run restored on another machine, multipark/benchmark/store.py)
RESUME_FREE = ("init_from",)
STEP_FIELDS = ("stage1_steps", "stage2_steps")


def config_differences(recorded: dict, config: dict, ignore: tuple[str, ...] = ()) -> list[str]:
    """Dotted names of the fields whose values differ between two config mappings."""
    out = []
    for k in sorted(set(recorded) | set(config)):
        if k in ignore:
            continue
        a, b = recorded.get(k), config.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out += [f"{k}.{sub}" for sub in config_differences(a, b)]
        elif a != b:
            out.append(k)
    return out


def check_resume(config: TrainConfig, out: str | Path, extend: bool = False) -> None:
    """Refuse to resume ``out`` with ``config`` where that would not continue the same run.

    Raises:
        InputError: ``out/last.pt`` is no checkpoint, holds no training state, was written by a run
            with another config (the message names the differing fields), or, with ``extend``, the
            new step counts contradict the steps done.
    """
    from multipark.training.checkpoint import load_checkpoint

    last = Path(out) / "last.pt"
    if not last.exists():
        return  # nothing written yet: the run starts from step 0
    state = load_checkpoint(last)  # InputError: not a checkpoint
    missing = [k for k in ("optimizer", "scheduler", "step", "rng") if k not in state]
    if missing:
        raise InputError(f"holds no training state ({', '.join(missing)} missing), so a run cannot resume from "
                         "it", file=str(last))
    # fields added after the checkpoint was written: their defaults (what that run did), in every section
    try:
        recorded = TrainConfig.from_dict(state["config"]).to_dict()
    except (ValueError, TypeError):  # a config this code cannot read: compared as written
        recorded = {**{k: v for k, v in TrainConfig().to_dict().items() if not isinstance(v, dict)},
                    **state["config"]}
    ignore = FREE_FIELDS + RESUME_FREE + (STEP_FIELDS if extend else ())
    diff = config_differences(recorded, config.to_dict(), ignore)
    if diff:
        shown = ", ".join(diff[:8]) + (f" and {len(diff) - 8} more" if len(diff) > 8 else "")
        hint = "" if extend or not set(diff) <= set(STEP_FIELDS) else "; add --extend to change the step counts"
        raise InputError(f"was written by a run with another config ({shown} differ); resume with the config in "
                         f"{Path(out) / 'config.yaml'}, or use another --out{hint}", file=str(last))
    if extend:
        step, old1 = int(state["step"]), int(recorded.get("stage1_steps", 0))
        if step >= old1 and config.stage1_steps != old1:
            raise InputError(f"the run has finished stage 1 ({old1} steps, {step} done): stage1_steps cannot change "
                             f"to {config.stage1_steps}", file=str(last))
        if step < old1 and config.stage1_steps < step:
            raise InputError(f"the run is at step {step} of stage 1: stage1_steps cannot drop to "
                             f"{config.stage1_steps}", file=str(last))
