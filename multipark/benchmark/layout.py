"""Where a benchmark keeps its files under its output folder, and when a file is up to date.

    OUT/runs/NAME/        training run (final.pt, last.pt, config.yaml, train.csv, benchmark.json)
    OUT/plans/NAME/SET.json    plans of a run (or of the expert) on a test set
    OUT/metrics/NAME/SET.json  their scores (multipark evaluate's JSON)
    OUT/plans/NAME/drives-SET.json    closed-loop drives of a run on a fixed suite (drive JSON; while
                                      driving, the finished ones in drives-SET.json.partial.jsonl)
    OUT/metrics/NAME/drives-SET.json  their closed-loop scores (multipark evaluate's JSON on drives)
    OUT/timing/table_II.json   Table II's measurements
    OUT/tables/table_N.md, .csv
    OUT/figures/methods.png    the figure (methods.json: what it shows, to redraw it only on change;
                               plans.json: the plans it draws)
    OUT/results.md

Whether a file is up to date is decided by the digests of its sources that it records
(:mod:`multipark.benchmark.provenance`); the spec's ``store`` keeps a copy of the finished runs and
the scores in the repository (:mod:`multipark.benchmark.store`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Layout:
    """Paths of one benchmark output folder."""

    root: Path

    def run_dir(self, run: str) -> Path:
        return self.root / "runs" / run

    def checkpoint(self, run: str) -> Path:
        """The finished run's checkpoint (written once all its steps are done)."""
        return self.run_dir(run) / "final.pt"

    def plans(self, run: str, test_set: str) -> Path:
        return self.root / "plans" / run / f"{test_set}.json"

    def metrics(self, run: str, test_set: str) -> Path:
        return self.root / "metrics" / run / f"{test_set}.json"

    def drives(self, run: str, test_set: str) -> Path:
        """The closed-loop drive file of a run (or of the expert) on a test set, beside its plans."""
        return self.root / "plans" / run / f"drives-{test_set}.json"

    def drive_metrics(self, run: str, test_set: str) -> Path:
        """The closed-loop scores of those drives, beside the open-loop scores."""
        return self.root / "metrics" / run / f"drives-{test_set}.json"

    def timing(self) -> Path:
        return self.root / "timing" / "table_II.json"

    def table(self, table_id: str, ext: str) -> Path:
        return self.root / "tables" / f"table_{table_id}.{ext}"

    def figure(self) -> Path:
        return self.root / "figures" / "methods.png"

    def results(self) -> Path:
        return self.root / "results.md"

