"""The "Closed loop" section of ``results.md``: what was driven, how, and open- vs closed-loop success per level."""

from __future__ import annotations

from multipark.benchmark.closed_loop import ClosedLoopStore, drive_config, driven_scenes
from multipark.benchmark.eval_sets import EvalSet
from multipark.benchmark.runs import Run
from multipark.benchmark.spec import COMPARISON_TABLES, EXPERT, BenchmarkSpec
from multipark.benchmark.tables import OVERALL, MetricStore
from multipark.dataset.splits import SUITE_DIFFICULTIES
from multipark.metrics.aggregate import aggregate

HEADER = ["Method", "Set", "Scenes", "Open-loop succ. (%)", "Closed-loop succ. (%) [95 % CI]", "CL coll. rate (%)",
          "Parked (%)", "Time to park, median (s)", "Replans (mean)"]


def _label(spec: BenchmarkSpec, runs: dict[str, Run], folder: str) -> str:
    """Table I's label of a run folder (its first row naming it), else the folder's name."""
    for tid in COMPARISON_TABLES:
        for label, name in (spec.tables[tid].rows.items() if tid in spec.tables else ()):
            if (EXPERT if name == EXPERT else runs[name].name) == folder:
                return label
    return folder


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100.0 * v:.1f}"


def _open_success(store: MetricStore, run: str, parts: tuple[str, ...], ids: set[str]) -> float | None:
    """Open-loop success of ``run`` on the driven scenes of ``parts`` (``None``: its scores are not up to date)."""
    rows = []
    for p in parts:
        r = store.rows(run, p)
        if r is None:
            return None
        rows += [x for x in r if x["scene_id"] in ids]
    return aggregate(rows)["succ_rate"] if rows else None


def _rule(spec: BenchmarkSpec) -> str:
    """The replanning rule, from the driving's settings."""
    c = drive_config(spec.closed_loop.replan)
    if not spec.closed_loop.replan:
        return "Replanning is off (`closed_loop.replan: false`): each drive follows its first plan to its end."
    return (f"The car replans from its executed pose, with fresh inputs from there: standing at every gear shift "
            f"(keeping the gear the previous plan was about to drive), after drifting more than "
            f"{c.drift_distance:g} m or {c.drift_heading_deg:g}° from its path (braked to a stop first), and "
            f"after stopping short of the slot (up to {c.stop_short_attempts} times); at most {c.max_plans} plans "
            f"per drive. A drive ends parked (cover > {c.parked_cover:g}, heading within "
            f"{c.parked_heading_deg:g}°), on a collision, after {c.time_limit:g} simulated seconds, without a plan, "
            "or stopped short.")


def closed_loop_section(spec: BenchmarkSpec, runs: dict[str, Run], sets: dict[str, EvalSet],
                        store: MetricStore, closed: ClosedLoopStore) -> list[str]:
    """The Markdown lines of the section (a heading, what was driven and how, and a table per driven run and set)."""
    counts = {d: len(driven_scenes(spec, sets[d])) for d in SUITE_DIFFICULTIES if d in sets}
    n = spec.closed_loop.scenes
    lines = ["## Closed loop", "",
             "Each listed planner (`closed_loop.runs`, built as for its plans) drives the simulated car "
             "(`multipark drive`: a kinematic bicycle at 20 Hz, a jerk-limited speed profile per gear segment, "
             "MPC tracking) from each scene's start, and the paper's metrics are taken on the executed trajectory "
             f"(Table I's CL columns). Driven scenes per level: {', '.join(f'{d} {k}' for d, k in counts.items())} "
             f"({'all the scenes the open loop uses' if n is None else f'the first {n} of each suite the open loop uses'}"
             "; the DLP scenes are not driven). "
             "Planning time is excluded from the simulated clock: the car plans standing and the clock does not "
             "run while it plans. " + _rule(spec) + " Open-loop success is on the same scenes.", ""]
    if n is not None and any(n > len(sets[d].scenes) for d in counts):
        lines += [f"`closed_loop.scenes` asks for {n} scenes per suite; the open-loop evaluation uses fewer, so "
                  "those are driven.", ""]
    lines += ["| " + " | ".join(HEADER) + " |", "|" + "|".join([":---", ":---"] + ["---:"] * (len(HEADER) - 2)) + "|"]
    missing: list[str] = []
    for folder in closed.driven:
        for s in [*SUITE_DIFFICULTIES, OVERALL]:
            parts = SUITE_DIFFICULTIES if s == OVERALL else (s,)
            m, miss = closed.metrics(folder, parts)
            missing += [x for x in miss if x not in missing]
            ids = {sc.id for p in parts for sc in driven_scenes(spec, sets[p])}
            if m is None:
                cells = ["–"] * 7
            else:
                ci = m.get("succ_rate_ci")
                succ = _pct(m["succ_rate"]) + ("" if ci is None else f" [{_pct(ci[0])}, {_pct(ci[1])}]")
                ttp, rep = m.get("time_to_park_median"), m.get("replans_mean")
                cells = [str(m["scenes"]), _pct(_open_success(store, folder, parts, ids)), succ,
                         _pct(m["coll_rate"]), _pct(m.get("parked_rate")), "–" if ttp is None else f"{ttp:.1f}",
                         "–" if rep is None else f"{rep:.2f}"]
            lines.append("| " + " | ".join([_label(spec, runs, folder), s, *cells]) + " |")
    lines.append("")
    if missing:
        lines += [f"Pending (\"–\" cells); missing: {', '.join(missing)}.", ""]
    return lines
