"""Training logs: CSV files (``train.csv``, ``val.csv``) and TensorBoard when it is installed."""

from __future__ import annotations

import csv
from pathlib import Path


def truncate_log(path: Path, max_step: int) -> None:
    """Drop the rows logged after ``max_step`` (a resumed run writes them again)."""
    if not path.exists():
        return
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    keep = [rows[0]] + [r for r in rows[1:] if r and int(float(r[0])) <= max_step]
    with path.open("w", newline="") as f:
        csv.writer(f).writerows(keep)


class TrainLogger:
    """Append rows of scalars keyed by step; a no-op on ranks other than 0."""

    def __init__(self, out_dir: str | Path, enabled: bool = True, resume_step: int | None = None) -> None:
        self.enabled = enabled
        self.out_dir = Path(out_dir)
        self.tb = None
        if not enabled:
            return
        for name in ("train.csv", "val.csv"):
            if resume_step is not None:
                truncate_log(self.out_dir / name, resume_step)
            else:
                (self.out_dir / name).unlink(missing_ok=True)
        try:
            from torch.utils.tensorboard import SummaryWriter  # optional dependency
            self.tb = SummaryWriter(str(self.out_dir / "tb"), purge_step=resume_step)
        except ImportError:
            self.tb = None

    def log(self, name: str, step: int, values: dict[str, float]) -> None:
        """Append ``{"step": step, **values}`` to ``<name>.csv`` (columns fixed by the file's first row)."""
        if not self.enabled:
            return
        path = self.out_dir / f"{name}.csv"
        row = {"step": step, **values}
        new = not path.exists() or path.stat().st_size == 0
        if new:
            fieldnames = list(row)
        else:
            with path.open(newline="") as f:
                fieldnames = next(csv.reader(f))
        with path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fieldnames, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(row)
        if self.tb is not None:
            for k, v in values.items():
                self.tb.add_scalar(f"{name}/{k}", v, step)

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()
