"""``multipark benchmark``'s closed loop: Table I's CL columns, the drive files, resuming, ``--no-closed-loop``.

The spec of tests/test_benchmark.py, cut to Table I with two tiny runs, one scene per suite, and
the expert and MultiPark driven in this process (one worker).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.helpers import assert_one_line_error, run_cli, simple_scene
from tests.test_benchmark import TINY_DATASET, tiny_spec, write_spec

SUITES = ("normal", "complex", "extreme")
CL_HEADERS = ("CL succ. (%)", "CL coll. rate (%)", "CL time to park, median (s)")


@pytest.fixture
def root(tmp_path, monkeypatch):
    """The test folder (also the working directory), with the dataset recipe and a one-scene 'DLP' file."""
    from multipark.io.scene_io import write_scenes

    monkeypatch.chdir(tmp_path)
    (tmp_path / "ds.yaml").write_text(yaml.safe_dump(TINY_DATASET))
    real = simple_scene("dlp-000")
    real.difficulty, real.slot_type = "real", "unknown"
    write_scenes(tmp_path / "dlp.json", [real])
    return tmp_path


def closed_spec(root: Path, closed_loop: dict | None = None) -> dict:
    """Table I only (expert, OnlyReg, MultiPark); ``closed_loop`` as given (``None``: no section)."""
    spec = tiny_spec(root, runs={"mp": {"base": "multipark_cpu"}, "onlyreg": {"base": "onlyreg_cpu"}},
                     tables={"I": {"rows": {"Expert": "expert", "OnlyReg": "onlyreg", "MultiPark": "mp"}}})
    if closed_loop is not None:
        spec["closed_loop"] = closed_loop
    return spec


def table_rows(markdown: str) -> dict[str, list[dict[str, str]]]:
    """Table I's Markdown -> per block (its bold subtitle) the rows as ``{header: cell}``."""
    blocks: dict[str, list[dict[str, str]]] = {}
    title, header = None, None
    for line in markdown.splitlines():
        if line.startswith("**"):
            title, header = line.strip("*").split(" (")[0], None
        elif line.startswith("|") and title is not None:
            cells = [c.strip() for c in line.strip("|").split("|")]
            if header is None:
                header = cells
            elif not cells[0].startswith(":-"):
                blocks.setdefault(title, []).append(dict(zip(header, cells)))
    return blocks


def file_times(out: Path, pattern: str) -> dict[str, int]:
    return {str(p.relative_to(out)): p.stat().st_mtime_ns for p in sorted(out.rglob(pattern))}


def test_closed_loop_columns_drive_files_reuse_and_switch_off(root, capsys, monkeypatch):
    out = root / "out"
    # without the section: the reference tables (this call trains, plans and scores)
    spec = write_spec(root, closed_spec(root))
    code, _, err = run_cli(capsys, "benchmark", "--config", spec, "--out", out, "--no-progress")
    assert code == 0, err
    plain = {p: (out / p).read_bytes() for p in ("tables/table_I.md", "tables/table_I.csv", "results.md")}
    assert "CL succ" not in plain["tables/table_I.md"].decode() and not list(out.rglob("drives-*"))

    # with it: the expert and MultiPark are driven on each suite; OnlyReg is not
    spec = write_spec(root, closed_spec(root, {"runs": ["expert", "mp"], "scenes": 1, "workers": 1}))
    code, stdout, err = run_cli(capsys, "benchmark", "--config", spec, "--out", out, "--no-progress")
    assert code == 0, err
    assert "Table I: complete" in stdout and "closed loop, expert on normal (1 scenes)" in stdout
    for run in ("expert", "mp"):
        for s in SUITES:
            assert (out / "plans" / run / f"drives-{s}.json").exists(), (run, s)
            assert (out / "metrics" / run / f"drives-{s}.json").exists(), (run, s)
    assert not (out / "plans" / "onlyreg" / "drives-normal.json").exists()
    assert not (out / "plans" / "expert" / "drives-dlp.json").exists() and not list(out.rglob("*.partial.jsonl"))
    table = (out / "tables" / "table_I.md").read_text()
    blocks, before = table_rows(table), table_rows(plain["tables/table_I.md"].decode())
    for title in ("overall", *SUITES):
        for row, old in zip(blocks[title], before[title]):
            assert {k: v for k, v in row.items() if k not in CL_HEADERS} == old  # the open loop as it was
            assert all(h in row for h in CL_HEADERS)
            if row["Method"] == "OnlyReg":
                assert [row[h] for h in CL_HEADERS] == ["–"] * 3
            else:
                assert row["CL succ. (%)"] != "–" and row["CL coll. rate (%)"] != "–"
    assert not any(h in blocks["dlp"][0] for h in CL_HEADERS)  # the DLP scenes are not driven
    expert = next(r for r in blocks["overall"] if r["Method"] == "Expert")
    assert expert["CL succ. (%)"] == "100.0" and expert["CL time to park, median (s)"] != "–"
    assert "CL: closed loop" in table and "normal 1, complex 1, extreme 1" in table
    results = (out / "results.md").read_text()
    section = results[results.index("## Closed loop"):results.index("## Figure")]
    for text in ("Driven scenes per level: normal 1, complex 1, extreme 1", "excluded from the simulated clock",
                 "every gear shift", "drifting", "stopping short", "| Expert | normal | 1 |", "| MultiPark | overall | 3 |"):
        assert text in section, text
    assert "OnlyReg" not in section
    csv_text = (out / "tables" / "table_I.csv").read_text()
    assert "cl_succ_rate" in csv_text.splitlines()[0] and "cl_succ_rate_lo" in csv_text

    # a second call drives and scores nothing: the drive files and their scores are up to date
    drives = file_times(out, "drives-*.json")
    assert len(drives) == 12

    def refuse(self, scene):
        raise AssertionError("drove again")

    monkeypatch.setattr("multipark.sim.closed_loop.ClosedLoopDriver.drive", refuse)
    code, stdout, err = run_cli(capsys, "benchmark", "--config", spec, "--out", out, "--no-progress")
    assert code == 0, err
    assert file_times(out, "drives-*.json") == drives and "closed loop," not in stdout
    assert (out / "tables" / "table_I.md").read_text() == table

    # --no-closed-loop: the tables and results.md as without the section (but for the command line)
    code, _, err = run_cli(capsys, "benchmark", "--config", spec, "--out", out, "--no-progress", "--no-closed-loop")
    assert code == 0, err
    assert (out / "tables" / "table_I.md").read_bytes() == plain["tables/table_I.md"]
    assert (out / "tables" / "table_I.csv").read_bytes() == plain["tables/table_I.csv"]
    results = (out / "results.md").read_text()
    assert " --no-closed-loop" in results
    assert results.replace(" --no-closed-loop", "") == plain["results.md"].decode()


def _drive(scene_id: str):
    from multipark.io.drive_io import Drive

    rows = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.05, 0.01, 0.0, 0.0, 0.2, 0.0, 1.0]])
    return Drive(scene_id=scene_id, ok=False, reason="stopped_short", dt=0.05, trajectory=rows)


class ScriptedDriver:
    """Stands in for ClosedLoopDriver: a fixed short drive per scene, failing on the scene ids in ``fail``."""

    def __init__(self, fail: tuple[str, ...] = ()):
        self.fail = fail
        self.driven: list[str] = []

    def drive(self, scene):
        if scene.id in self.fail:
            raise KeyboardInterrupt  # as a kill would stop the call
        self.driven.append(scene.id)
        return _drive(scene.id)


def test_a_killed_drive_set_resumes_from_its_finished_drives(tmp_path):
    from multipark.benchmark.closed_loop import drive_set, partial_path
    from multipark.io.drive_io import read_drives

    scenes = [simple_scene(f"s-{i}") for i in range(4)]
    path = tmp_path / "plans" / "mp" / "drives-normal.json"
    extra = {"run": "mp", "settings": {"planner": {"top_k": 1}, "drive": {"replan": True}},
             "sources": {"scenes": "aaaa", "weights": "bbbb"}}

    first = ScriptedDriver(fail=("s-2",))
    with pytest.raises(KeyboardInterrupt):
        drive_set(first, scenes, path, "scripted", extra, progress=False)
    assert first.driven == ["s-0", "s-1"] and not path.exists()
    partial = partial_path(path)
    lines = partial.read_text().splitlines()
    assert len(lines) == 3  # the header and the two finished drives
    partial.write_text("\n".join(lines) + '\n{"scene_id": "s-2", "ok": fal')  # a line cut by the kill

    again = ScriptedDriver()
    drives = drive_set(again, scenes, path, "scripted", extra, progress=False)
    assert again.driven == ["s-2", "s-3"]  # only what was not finished
    assert [d.scene_id for d in drives] == [s.id for s in scenes] and not partial.exists()
    name, read = read_drives(path)
    assert name == "scripted" and [d.scene_id for d in read] == [s.id for s in scenes]

    # finished drives of other settings, or made from other weights or scenes, are driven again
    for change in ("settings", "source"):
        with pytest.raises(KeyboardInterrupt):
            drive_set(ScriptedDriver(fail=("s-1",)), scenes, path, "scripted", extra, progress=False)
        assert len(partial.read_text().splitlines()) == 2  # s-0 finished
        other = extra
        if change == "settings":
            other = dict(extra, settings={"planner": {"top_k": 2}, "drive": {"replan": True}})
        else:
            other = dict(extra, sources={"scenes": "aaaa", "weights": "cccc"})
        redo = ScriptedDriver()
        drive_set(redo, scenes, path, "scripted", other, progress=False)
        assert redo.driven == [s.id for s in scenes], change


@pytest.mark.parametrize("section, words", [
    ({"runs": ["expert", "nope"]}, ["bench.yaml", "closed_loop.runs[1]", "unknown run 'nope'"]),
    ({"runs": ["mp"], "scenes": 0}, ["bench.yaml", "closed_loop.scenes", ">= 1"]),
    ({"runs": ["mp"], "workers": 0}, ["bench.yaml", "closed_loop.workers", ">= 1"]),
    ({"runs": "mp"}, ["bench.yaml", "closed_loop.runs", "a list of strings"]),
    ({"runs": ["mp", "mp"]}, ["bench.yaml", "closed_loop.runs[1]", "twice"]),
    ({"runs": ["mp"], "replan": "yes"}, ["bench.yaml", "closed_loop.replan", "true or false"]),
    ({"runs": ["mp"], "scene": 3}, ["bench.yaml", "closed_loop.scene", "unknown field"]),
    ([1], ["bench.yaml", "closed_loop", "mapping"]),
])
def test_a_bad_closed_loop_section_is_refused(root, capsys, section, words):
    path = write_spec(root, closed_spec(root, section))
    code, _, err = run_cli(capsys, "benchmark", "--config", path, "--out", root / "out", "--no-progress")
    line = assert_one_line_error(code, err)
    for w in words:
        assert w in line, line
    assert not (root / "out").exists()


def test_closed_loop_sections_that_switch_it_off_and_the_packaged_one():
    from multipark.benchmark.spec import load_spec
    from multipark.training.config import resolve_config

    spec = load_spec(resolve_config("benchmark_cpu"))
    cl = spec.closed_loop
    assert cl.runs == ("expert", "multipark", "multipark_cam") and cl.scenes == 100 and cl.workers == 2 and cl.replan
    assert cl.enabled


@pytest.mark.parametrize("section", [None, {}, {"runs": []}])
def test_an_empty_or_absent_section_drives_nothing(root, section):
    from multipark.benchmark.spec import load_spec

    spec = load_spec(write_spec(root, closed_spec(root, section)))
    assert not spec.closed_loop.enabled
