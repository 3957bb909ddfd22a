"""``multipark benchmark`` on a tiny spec: trains, plans, scores, writes the tables; resumes; refuses bad input.

The spec trains tiny models for a few steps on a four-scene dataset, and tests on one scene per
difficulty plus a one-scene stand-in for the DLP file, so the whole file runs in well under a
minute on 2 cores. Nothing outside the test's temporary folder is read or written.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import yaml

from tests.helpers import assert_one_line_error, run_cli, simple_scene

TINY_DATASET = {"dataset": {"scenes": 4, "seed": 5, "shard_size": 2, "difficulty_mix": {"normal": 1.0},
                            "type_mix": {"perpendicular": 1.0}, "expert_time_limit": 3.0}}
TINY_MODEL = {"encoder_channels": [4, 8, 8], "d_model": 16, "n_heads": 2, "n_dec_layers": 1, "ffn_dim": 32}


def tiny_spec(root: Path, **changes) -> dict:
    """A benchmark spec whose every run is tiny; ``changes`` replace top-level sections."""
    spec = {
        "budget": {"stage1_steps": 3, "stage2_steps": 2, "stage2_methods": ["multipark", "onlyreg"]},
        "seed": 0,
        "common": {"data": {"train_dir": str(root / "data" / "train"), "train_dataset": str(root / "ds.yaml"),
                            "val_dir": str(root / "data" / "val"), "val_scenes": 0, "workers": 1,
                            "max_points": 64, "extra_train": []},  # not multipark_cpu's supplement
                   "model": TINY_MODEL, "batch_size": 2, "processes": 1, "warmup_steps": 1, "val_every": 0, "ckpt_every": 2,
                   "log_every": 1, "num_threads": 1, "loss.rollout_top_k": 1},
        "suites": {"dir": str(root / "suites"), "count": 1, "scenes": 1},
        "dlp": {"file": str(root / "dlp.json")},
        "expert": {"time_limit": 1.0, "workers": 1},
        "timing": {"scenes": 1, "warmup": 0},
        "runs": {"mp": {"base": "multipark_cpu"},
                 "mp_same": {"base": "multipark_cpu", "overrides": {"loss.outcome_modalities": "all"}},
                 "onlyreg": {"base": "onlyreg_cpu"},
                 "mp_noarg": {"base": "multipark_cpu", "overrides": {"stage2_steps": 0}}},
        "tables": {"I": {"rows": {"Expert": "expert", "OnlyReg": "onlyreg", "MultiPark": "mp"},
                         "paper_succ": {"OnlyReg": 0.747, "MultiPark": 0.7895}},
                   "II": {"rows": {"OnlyReg": "onlyreg", "MultiPark": "mp"}, "reference": "MultiPark"},
                   "III": {"rows": {"all": "mp", "all again": "mp_same"}},
                   "IV": {"rows": {"w/o argmax": "mp_noarg", "full": "mp"}},
                   "V": {"rows": {"MultiPark full": "mp"}}},
    }
    spec.update(changes)
    return spec


def write_spec(root: Path, spec: dict, name: str = "bench.yaml") -> Path:
    path = root / name
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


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


def work_files(out: Path) -> dict[str, int]:
    """Modification times of every file a call trains, plans, scores or times (not the tables it rewrites)."""
    return {str(p.relative_to(out)): p.stat().st_mtime_ns for part in ("runs", "plans", "metrics", "timing")
            for p in sorted((out / part).rglob("*")) if p.is_file()}


def test_benchmark_trains_plans_scores_writes_and_resumes(root, capsys):
    spec = write_spec(root, tiny_spec(root, common={**tiny_spec(root)["common"], "stop_at_step": 2}))
    out = root / "out"

    # a first call stopped after 2 steps of each run, as a killed benchmark would be
    code, _, err = run_cli(capsys, "benchmark", "--config", spec, "--out", out, "--train-only", "--no-progress")
    assert code == 0, err
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["mp", "mp_noarg", "onlyreg"]  # mp_same is mp
    assert not (out / "runs" / "mp" / "final.pt").exists() and (out / "runs" / "mp" / "last.pt").exists()
    with (out / "runs" / "mp" / "train.csv").open() as f:
        before = list(csv.DictReader(f))
    assert [int(r["step"]) for r in before] == [1, 2]

    # the full call resumes each run at step 2 and finishes it, then plans, scores and writes
    spec = write_spec(root, tiny_spec(root))
    docs = root / "docs" / "results.md"
    docs.parent.mkdir()
    code, stdout, err = run_cli(capsys, "benchmark", "--config", spec, "--out", out, "--docs", docs,
                                "--no-progress")
    assert code == 0, err
    with (out / "runs" / "mp" / "train.csv").open() as f:
        after = list(csv.DictReader(f))
    assert [int(r["step"]) for r in after] == [1, 2, 3, 4, 5] and after[:2] == before  # continued, not redone
    assert yaml.safe_load((out / "runs" / "mp_noarg" / "config.yaml").read_text())["stage1_steps"] == 5  # same budget
    for run in ("expert", "mp", "onlyreg", "mp_noarg"):
        for s in ("normal", "complex", "extreme", "dlp"):
            assert (out / "plans" / run / f"{s}.json").exists() and (out / "metrics" / run / f"{s}.json").exists()
    for t in ("I", "II", "III", "IV", "V"):
        assert f"Table {t}: complete" in stdout
        assert (out / "tables" / f"table_{t}.md").exists() and (out / "tables" / f"table_{t}.csv").exists()
    table_i = (out / "tables" / "table_I.md").read_text()
    assert "Expert" in table_i and "dlp (1 scene)" in table_i and "Succ. rate" in table_i
    assert "95 % Wilson interval" in table_i and "leads in succ. rate" in table_i  # intervals, the overlap screen
    assert "gap to the expert's success" in table_i and "Success ordering, the paper's Table I: MultiPark > OnlyReg" in table_i
    with (out / "tables" / "table_I.csv").open() as f:
        learned = [r for r in csv.DictReader(f) if r["label"] == "MultiPark" and r["set"] == "normal"]
    assert len(learned) == 1 and float(learned[0]["succ_rate_lo"]) <= float(learned[0]["succ_rate"])
    assert float(learned[0]["succ_rate_hi"]) > 0.0 and float(learned[0]["coll_rate_hi"]) > 0.0  # 1 scene: wide
    assert "Wilson" not in (out / "tables" / "table_III.md").read_text()  # Table III has no rate
    with (out / "tables" / "table_II.csv").open() as f:
        rows = {r["label"]: r for r in csv.DictReader(f)}
    assert float(rows["MultiPark"]["plan_ratio"]) == 1.0 and float(rows["OnlyReg"]["plan_median_ms"]) > 0
    assert float(rows["MultiPark"]["one_plan_ratio"]) == 1.0 and float(rows["OnlyReg"]["one_network_median_ms"]) > 0
    timing = yaml.safe_load((out / "timing" / "table_II.json").read_text())  # JSON is YAML
    assert all(c <= 1 for r in timing["results"].values() for c in r["one"]["candidates"])  # one candidate each
    assert max(timing["results"]["onlyreg"]["candidates"]) <= 1  # OnlyReg's default: one path
    assert "all and all again are one run" in (out / "tables" / "table_III.md").read_text()
    results = (out / "results.md").read_text()
    for text in ("## Command", "multipark benchmark --config", "## Machine", "CPU:", "torch ", "4 scenes (seed 5)",
                 "training seed 0", "| `mp` | `mp_same` |", "### Table V", "![methods](figures/methods.png)"):
        assert text in results, text
    assert "Pending" not in results
    assert (out / "figures" / "methods.png").stat().st_size > 10_000
    assert "![methods](results/methods.png)" in docs.read_text()
    assert (root / "docs" / "results" / "methods.png").exists()

    # a second call trains, plans, scores and times nothing
    before = work_files(out)
    assert "runs/mp/final.pt" in before and "timing/table_II.json" in before
    code, stdout, err = run_cli(capsys, "benchmark", "--config", spec, "--out", out, "--no-progress")
    assert code == 0, err
    assert work_files(out) == before
    assert "timing" not in stdout and "Table I: complete" in stdout

    # other planner settings: the learned runs are planned, scored and timed again, nothing is retrained
    spec = write_spec(root, tiny_spec(root, planner={"top_k": 1}))
    code, stdout, err = run_cli(capsys, "benchmark", "--config", spec, "--out", out, "--no-progress")
    assert code == 0, err
    after = work_files(out)
    changed = {k for k in before if after[k] != before[k]}
    assert {k for k in changed if k.startswith("runs/")} == set()
    assert "plans/mp/normal.json" in changed and "metrics/onlyreg/dlp.json" in changed
    assert "timing/table_II.json" in changed and "plans/expert/normal.json" not in changed


def test_table_ii_reports_every_method_at_one_candidate_beside_its_default(tmp_path):
    from types import SimpleNamespace

    from multipark.benchmark.spec import load_spec
    from multipark.benchmark.tables import build_timing_table
    from multipark.benchmark.timing import ONE_CANDIDATE

    spec = load_spec(write_spec(tmp_path, tiny_spec(tmp_path)))
    runs = {n: SimpleNamespace(name=n) for n in ("onlyreg", "mp")}

    def res(plan: float, net: float, cands: int) -> dict:
        return {"plan_ms": [plan] * 3, "network_ms": [net] * 3, "candidates": [cands] * 3}

    record = {"settings": {"warmup": 0, "top_k": 4, "one_candidate": ONE_CANDIDATE}, "scenes": ["a", "b", "c"],
              "results": {"onlyreg": {**res(20, 10, 1), "one": res(20, 10, 1)},
                          "mp": {**res(80, 40, 8), "one": res(24, 12, 1)}}}
    table = build_timing_table(spec, runs, record, [])
    rec = {r["label"]: r for r in table.blocks[0].records}
    assert rec["MultiPark"]["candidates"] == 8 and rec["OnlyReg"]["candidates"] == 1
    assert rec["OnlyReg"]["plan_ratio"] == 0.25 and rec["OnlyReg"]["one_plan_ratio"] == pytest.approx(20 / 24)
    assert rec["OnlyReg"]["one_network_ratio"] == pytest.approx(10 / 12)
    md = table.markdown()
    assert "| Method | Candidates | Plan median (ms)" in md and "1 cand.: plan / MultiPark" in md
    assert "| MultiPark | 8 | 80.0 |" in md and "| OnlyReg | 1 | 20.0 |" in md
    old = {**record, "results": {k: {x: y for x, y in v.items() if x != "one"} for k, v in record["results"].items()}}
    assert "| OnlyReg | 1 | 20.0 | 20.0 | 10.0 | 10.0 | 0.25× | 0.25× | – | – |" in build_timing_table(
        spec, runs, old, []).markdown()  # a record without the one-candidate timings: "–"


def test_missing_runs_leave_their_tables_pending(root, capsys):
    spec = write_spec(root, tiny_spec(root, dlp={"file": str(root / "absent.json")}))
    out = root / "out"
    code, stdout, err = run_cli(capsys, "benchmark", "--config", spec, "--out", out, "--no-train", "--tables",
                                "I,IV", "--runs", "expert", "--no-progress")
    assert code == 0, err
    assert "Table I: pending" in stdout and "onlyreg/normal" in stdout and "Table IV: pending" in stdout
    assert not (out / "runs").exists() and not (out / "tables" / "table_I.md").exists()
    assert (out / "metrics" / "expert" / "normal.json").exists()  # the expert's row is done
    results = (out / "results.md").read_text()
    assert "DLP scenes skipped" in results
    # Table I shows the expert's finished row, the missing ones as "–"; Table IV has no row yet
    table_i = results[results.index("### Table I:"):results.index("### Table IV:")]
    assert 'Pending ("–" cells); missing: onlyreg/normal' in table_i and "| Expert" in table_i
    table_iv = results[results.index("### Table IV:"):]
    assert "Pending; missing:" in table_iv and "| –" not in table_iv.split("## Figure")[0]


@pytest.mark.parametrize("change, words", [
    ({"runs": {"mp": {"base": "multipark_cpu", "overrides": {"model.use_oc": False}}}},
     ["bench.yaml", "runs.mp.overrides.model.use_oc"]),
    ({"runs": {"mp": {"base": "multipark_cpu", "overrides": {"model.use_occ": "no"}}}},
     ["bench.yaml", "model.use_occ", "true or false"]),
    ({"runs": {"mp": {"base": "no_such_config"}}}, ["bench.yaml", "runs.mp.base"]),
    ({"runs": {"mp": {"base": "multipark_cpu", "from_run": " "}}}, ["bench.yaml", "runs.mp", "from_run"]),
    ({"runs": {"mp": {"base": "multipark_cpu", "from_run": 3}}}, ["bench.yaml", "runs.mp.from_run"]),
    ({"budget": {"stage1_steps": "many"}}, ["bench.yaml", "budget.stage1_steps"]),
    ({"budget": {"stage_1": 3}}, ["bench.yaml", "budget.stage_1", "unknown field"]),
    ({"tables": {"VI": {"rows": {"x": "mp"}}}}, ["bench.yaml", "tables.VI", "unknown table"]),
    ({"tables": {"I": {"rows": {"x": "nope"}}}}, ["bench.yaml", "tables.I.rows.x", "unknown run 'nope'"]),
    ({"colour": "red"}, ["bench.yaml", "colour", "unknown field"]),
    ({"tables": {"I": {"rows": {"MultiPark": "mp"}, "paper_succ": {"Other": 0.5}}}},
     ["bench.yaml", "tables.I.paper_succ.Other", "not a row label"]),
    ({"tables": {"I": {"rows": {"MultiPark": "mp"}, "paper_succ": {"MultiPark": 79}}}},
     ["tables.I.paper_succ.MultiPark", "success rate in [0, 1]"]),
    ({"tables": {"I": {"rows": {"Expert": "expert", "MultiPark": "mp"}, "paper_succ": {"Expert": 0.9}}}},
     ["tables.I.paper_succ.Expert", "reference row"]),
    ({"tables": {"IV": {"rows": {"full": "mp"}, "paper_succ": {"full": 0.9}}}},
     ["tables.IV.paper_succ.full", "Tables I and Ic only"]),
])
def test_bad_spec_fields_are_refused(root, capsys, change, words):
    spec = tiny_spec(root)
    for key, value in change.items():
        spec[key] = {**spec[key], **value} if isinstance(spec.get(key), dict) else value
    path = write_spec(root, spec)
    code, _, err = run_cli(capsys, "benchmark", "--config", path, "--out", root / "out", "--no-progress")
    line = assert_one_line_error(code, err)
    for w in words:
        assert w in line, line
    assert not (root / "out").exists()


@pytest.mark.parametrize("args, words", [
    (["--runs", "mp,nope"], ["--runs", "unknown run 'nope'"]),
    (["--tables", "I,VI"], ["--tables", "unknown table 'VI'"]),
    (["--train-only", "--no-train"], ["not allowed with"]),
    (["--threads", "0"], ["--threads"]),
    (["--tables", ","], ["--tables"]),
])
def test_bad_arguments_are_refused(root, capsys, args, words):
    path = write_spec(root, tiny_spec(root))
    code, _, err = run_cli(capsys, "benchmark", "--config", path, "--out", root / "out", *args)
    line = assert_one_line_error(code, err)
    for w in words:
        assert w in line, line
    assert not (root / "out").exists()


def test_missing_spec_and_bad_outputs_are_refused(root, capsys):
    line = assert_one_line_error(*run_cli(capsys, "benchmark", "--config", "no_such_spec", "--out", "o")[::2])
    assert "no_such_spec" in line
    path = write_spec(root, tiny_spec(root))
    (root / "file").write_text("x")
    line = assert_one_line_error(*run_cli(capsys, "benchmark", "--config", path, "--out", root / "file")[::2])
    assert "not a directory" in line
    line = assert_one_line_error(*run_cli(capsys, "benchmark", "--config", path, "--out", "o", "--docs",
                                          root / "nodir" / "r.md")[::2])
    assert "does not exist" in line


def test_packaged_spec_resolves_and_shares_identical_runs():
    from multipark.benchmark.runs import resolve_runs
    from multipark.benchmark.spec import load_spec
    from multipark.training.config import load_config, resolve_config

    spec = load_spec(resolve_config("benchmark_cpu"))
    runs = resolve_runs(spec)
    assert runs["multipark_no_occ"] is runs["goalstatus"]  # MultiPark w/o OCC is GoalStatus: trained once
    owners = set(runs.values())
    raster = {r for r in owners if not r.config.model.camera_mode}
    assert {r.config.total_steps for r in raster} == {spec.budget.stage1_steps + spec.budget.stage2_steps}
    # the camera runs: the shipped camera checkpoint's budget and options, each from its method's raster run
    from multipark.model.config import CAMERA_FIELDS
    camera = load_config(resolve_config("multipark_camera"))
    def camera_settings(c):
        return (c.stage1_steps, c.stage2_steps, c.model.dropout, c.model.token_pool, c.loss.occ_kind_weight,
                tuple(repr(getattr(c.model, f)) for f in CAMERA_FIELDS))
    assert {camera_settings(r.config) for r in owners - raster} == {camera_settings(camera)}
    assert all(runs[r.init_from_run].config.model.kind == r.config.model.kind and
               not runs[r.init_from_run].config.model.camera_mode for r in owners - raster if r.init_from_run)
    assert runs["multipark_cam"].from_run == "multipark/assets/multipark_camera.pt"
    assert runs["parkinge2e"].config.stage2_steps == 0 and runs["multipark"].config.stage2_steps > 0
    assert runs["multipark_no_argmax"].config.stage2_steps == 0
    assert set(spec.tables) == {"I", "Ic", "II", "III", "IV", "V"}
    assert all(runs[n].config.model.camera_mode for n in spec.tables["Ic"].rows.values() if n != "expert")
    assert not any(runs[n].config.model.camera_mode for n in spec.tables["I"].rows.values() if n != "expert")
    # the stage-2 ablations share MultiPark's stage 1
    from multipark.training.stage1_share import shares_stage1
    for name in ("multipark_outcome_none", "multipark_outcome_winner", "multipark_no_imitation",
                 "multipark_no_endpoint"):
        assert shares_stage1(runs["multipark"].config, runs[name].config), name
    assert not shares_stage1(runs["multipark"].config, runs["multipark_no_argmax"].config)
    assert not shares_stage1(runs["multipark"].config, runs["multipark_cam"].config)
    # every run trains with the shipped recipe, and `multipark` (`multipark_cam`) is the shipped checkpoint's run:
    # the shipped weights stand for it, as they were trained from its very effective config
    from multipark.benchmark.adopt import adoption_problem
    from multipark.benchmark.runs import same_config
    shipped = load_config(resolve_config("multipark_cpu"))
    assert same_config(shipped.to_dict(), runs["multipark"].config)
    assert runs["multipark"].from_run == "multipark/assets/multipark_default.pt"
    repo = Path(__file__).resolve().parents[1]
    for name in ("multipark", "multipark_cam"):
        assert adoption_problem(runs[name], repo / runs[name].from_run) is None, name
    assert spec.store == "results/benchmark_cpu"
    assert {(r.config.processes, r.config.batch_size, r.config.noise.psd_drop_prob) for r in raster} == {
        (shipped.processes, shipped.batch_size, shipped.noise.psd_drop_prob)}


def test_a_run_folder_from_another_config_is_refused(root, capsys):
    path = write_spec(root, tiny_spec(root))
    folder = root / "out" / "runs" / "mp"
    folder.mkdir(parents=True)
    (folder / "benchmark.json").write_text('{"fingerprint": "0123456789ab"}')
    code, _, err = run_cli(capsys, "benchmark", "--config", path, "--out", root / "out", "--no-progress")
    line = assert_one_line_error(code, err)
    assert str(folder) in line and "another effective config" in line
    assert not (root / "out" / "plans").exists()


def test_a_recorded_config_matches_up_to_new_fields_left_at_their_default():
    from multipark.benchmark.runs import same_config
    from multipark.training.config import load_config, resolve_config

    cfg = load_config(resolve_config("goalstatus_cpu"))
    cfg.noise.psd_drop_prob = 0.0  # the field left at its default
    old = cfg.to_dict()
    del old["noise"]["psd_drop_prob"]  # a record written before the field existed
    old["num_threads"] = 7  # speed only
    assert same_config(old, cfg)
    cfg.noise.psd_drop_prob = 0.3  # the new field switched on: not what the record trained
    assert not same_config(old, cfg)
    cfg.noise.psd_drop_prob = 0.0
    cfg.loss.w_collision += 1.0
    assert not same_config(old, cfg)
    cfg.loss.w_collision -= 1.0
    old["noise"]["gone_field"] = 1  # a field the current code no longer has
    assert not same_config(old, cfg)
    assert not same_config(None, cfg)


def test_a_stage2_ablation_takes_its_stage1_from_the_full_run(root, capsys):
    from multipark.benchmark.layout import Layout
    from multipark.benchmark.report import _budget_lines, training_seconds
    from multipark.benchmark.runs import resolve_runs
    from multipark.benchmark.spec import load_spec

    spec = tiny_spec(root, runs={"mp": {"base": "multipark_cpu"},
                                 "mp_winner": {"base": "multipark_cpu",
                                               "overrides": {"loss.outcome_modalities": "winner"}}},
                     tables={"III": {"rows": {"all": "mp", "winner": "mp_winner"}}})
    path, out = write_spec(root, spec), root / "out"
    code, stdout, err = run_cli(capsys, "benchmark", "--config", path, "--out", out, "--train-only", "--no-progress")
    assert code == 0, err
    assert "mp_winner takes its stage 1 (3 steps) from mp" in stdout
    mp, winner = out / "runs" / "mp", out / "runs" / "mp_winner"
    assert (winner / "final.pt").exists() and (winner / "stage1_source.json").exists()
    rows = {name: list(csv.DictReader((d / "train.csv").open())) for name, d in (("mp", mp), ("w", winner))}
    assert [int(r["step"]) for r in rows["w"]] == [1, 2, 3, 4, 5]
    assert rows["w"][:3] == rows["mp"][:3] and rows["w"][3]["loss"] != rows["mp"][3]["loss"]
    own = sum(float(r["sec_per_step"]) for r in rows["w"][3:])  # its own stage 2 only (one row a step)
    assert 0 < training_seconds(winner) == pytest.approx(own)
    assert training_seconds(mp) == pytest.approx(sum(float(r["sec_per_step"]) for r in rows["mp"]))
    loaded = load_spec(path)
    lines = "\n".join(_budget_lines(loaded, list(dict.fromkeys(resolve_runs(loaded).values())), Layout(out)))
    assert "done (stage 1 from `mp`)" in lines


def test_table_ic_trains_and_plans_a_camera_mode_run_of_a_raster_base(root, capsys):
    from tests.camera_helpers import write_tiny_rig

    rig = write_tiny_rig(root)
    camera = {"model.input_mode": "camera", "model.camera_rig": str(rig), "model.camera_channels": [8, 8, 16],
              "model.camera_features": 8}
    spec = tiny_spec(root, runs={"mp": {"base": "multipark_cpu"},
                                 "mp_cam": {"base": "multipark_cpu", "overrides": camera}},
                     tables={"I": {"rows": {"Expert": "expert", "MultiPark": "mp"}},
                             "Ic": {"rows": {"Expert": "expert", "MultiPark": "mp_cam"}}},
                     closed_loop={"runs": ["mp_cam"], "scenes": 1, "workers": 2})  # driven in 2 processes
    path, out = write_spec(root, spec), root / "out"
    code, stdout, err = run_cli(capsys, "benchmark", "--config", path, "--out", out, "--no-progress")
    assert code == 0, err
    assert "Table Ic: complete" in stdout
    config = yaml.safe_load((out / "runs" / "mp_cam" / "config.yaml").read_text())
    assert config["model"]["input_mode"] == "camera" and "input_mode" not in yaml.safe_load(
        (out / "runs" / "mp" / "config.yaml").read_text())["model"]
    assert any((root / "data" / "train" / "cameras").iterdir())  # the camera run's images were rendered
    plans = yaml.safe_load((out / "plans" / "mp_cam" / "normal.json").read_text())
    assert "camera" in plans["planner"]
    table = (out / "tables" / "table_Ic.md").read_text()
    assert "camera input" in table and "MultiPark" in table and "Expert" in table
    assert "CL succ. (%)" in table and (out / "plans" / "mp_cam" / "drives-normal.json").exists()
    assert "### Table Ic" in (out / "results.md").read_text()


def test_overrides_may_set_the_fields_a_base_leaves_at_their_defaults(root):
    """``stage2_min_segments``, ``loss.collision_margin`` and ``data.extra_train`` are left out of a config's
    mapping at their defaults (old fingerprints stay); a run's overrides may still set them."""
    from multipark.benchmark.runs import effective_config, fingerprint
    from multipark.benchmark.spec import load_spec

    runs = {"mp": {"base": "multipark_cpu"},
            "mp_aimed": {"base": "multipark_cpu", "overrides": {"stage2_min_segments": 3,
                                                                "loss.collision_margin": 0.1}}}
    spec = load_spec(write_spec(root, tiny_spec(root, runs=runs, tables={"I": {"rows": {"MultiPark": "mp"}}})))
    plain, aimed = (effective_config(spec, n, spec.runs[n]) for n in ("mp", "mp_aimed"))
    assert plain.stage2_min_segments == 0 and plain.loss.collision_margin == 0.0 and plain.data.extra_train == ()
    assert aimed.stage2_min_segments == 3 and aimed.loss.collision_margin == 0.1
    assert "stage2_min_segments" not in plain.to_dict() and fingerprint(plain) != fingerprint(aimed)


def test_a_run_takes_a_finished_folder_of_its_own_config_instead_of_training(root, capsys):
    from multipark.benchmark.adopt import ADOPTED_FILE

    first = tiny_spec(root, runs={"mp": {"base": "multipark_cpu"}}, tables={"V": {"rows": {"full": "mp"}}})
    code, _, err = run_cli(capsys, "benchmark", "--config", write_spec(root, first, "first.yaml"), "--out",
                           root / "trained", "--train-only", "--no-progress")
    assert code == 0, err
    donor = root / "trained" / "runs" / "mp"
    runs = {"mp_winner": {"base": "multipark_cpu", "overrides": {"loss.outcome_modalities": "winner"}},
            "mp": {"base": "multipark_cpu", "from_run": str(donor)},  # after the ablation: taken first all the same
            "mp_other": {"base": "multipark_cpu", "overrides": {"loss.w_waypoint": 2.0}, "from_run": str(donor)}}
    spec = tiny_spec(root, runs=runs, tables={"III": {"rows": {"winner": "mp_winner", "all": "mp"}},
                                              "V": {"rows": {"full": "mp", "other": "mp_other"}}})
    out = root / "out"
    code, stdout, err = run_cli(capsys, "benchmark", "--config", write_spec(root, spec), "--out", out, "--train-only",
                                "--no-progress")
    assert code == 0, err
    mp = out / "runs" / "mp"
    assert f"mp is the finished run {donor}" in stdout
    assert (mp / "final.pt").read_bytes() == (donor / "final.pt").read_bytes()
    assert (mp / "train.csv").read_text() == (donor / "train.csv").read_text()  # taken, not trained again
    assert (mp / ADOPTED_FILE).exists() and not (mp / "last.pt").exists()
    assert "mp_winner shares its stage 1 with mp: mp first" in stdout
    assert "mp_winner takes its stage 1 (3 steps) from mp" in stdout  # from the copied stage1.pt
    assert stdout.index("mp is the finished run") < stdout.index("mp_winner takes its stage 1")
    # a folder trained from another config is not taken: the run trains itself and says why
    assert "mp_other trains itself" in stdout and "another config" in stdout
    assert (out / "runs" / "mp_other" / "final.pt").exists() and not (out / "runs" / "mp_other" / ADOPTED_FILE).exists()
    from multipark.benchmark.layout import Layout
    from multipark.benchmark.report import _budget_lines
    from multipark.benchmark.runs import resolve_runs
    from multipark.benchmark.spec import load_spec

    loaded = load_spec(root / "bench.yaml")
    lines = "\n".join(_budget_lines(loaded, list(dict.fromkeys(resolve_runs(loaded).values())), Layout(out)))
    assert f"the finished run `{donor}`, not trained again" in lines
    # a from_run that is not a finished folder: trained as any run
    bad = tiny_spec(root, runs={"mp": {"base": "multipark_cpu", "from_run": str(root / "nowhere")}},
                    tables={"V": {"rows": {"full": "mp"}}})
    code, stdout, err = run_cli(capsys, "benchmark", "--config", write_spec(root, bad, "bad.yaml"), "--out",
                                root / "out2", "--train-only", "--no-progress")
    assert code == 0, err
    assert "is neither a run folder nor a checkpoint" in stdout and (root / "out2" / "runs" / "mp" / "final.pt").exists()
    # a from_run naming a checkpoint of its config (the shipped one is the multipark run's): its final.pt alone
    asset = tiny_spec(root, runs={"mp": {"base": "multipark_cpu", "from_run": str(donor / "final.pt")}},
                      tables={"V": {"rows": {"full": "mp"}}})
    code, stdout, err = run_cli(capsys, "benchmark", "--config", write_spec(root, asset, "asset.yaml"), "--out",
                                root / "out4", "--train-only", "--no-progress")
    assert code == 0, err
    assert f"mp is the finished run {donor / 'final.pt'}" in stdout
    assert (root / "out4" / "runs" / "mp" / "final.pt").read_bytes() == (donor / "final.pt").read_bytes()
    assert not (root / "out4" / "runs" / "mp" / "train.csv").exists()
    # a copy killed before its final.pt, whose source then no longer stands for the run: cleaned, then trained
    from multipark.benchmark.adopt import COPIED
    folder = root / "out3" / "runs" / "mp"
    folder.mkdir(parents=True)
    for name in COPIED:
        if (donor / name).exists():
            (folder / name).write_bytes((donor / name).read_bytes())
    (folder / ADOPTED_FILE).write_text(json.dumps({"source": str(donor)}))
    killed = tiny_spec(root, runs={"mp": {"base": "multipark_cpu", "overrides": {"loss.w_waypoint": 3.0},
                                          "from_run": str(donor)}}, tables={"V": {"rows": {"full": "mp"}}})
    code, stdout, err = run_cli(capsys, "benchmark", "--config", write_spec(root, killed, "killed.yaml"), "--out",
                                root / "out3", "--train-only", "--no-progress")
    assert code == 0, err
    assert "mp trains itself" in stdout and not (folder / ADOPTED_FILE).exists()
    assert (folder / "final.pt").exists() and (folder / "train.csv").read_text() != (donor / "train.csv").read_text()


def test_a_data_parallel_run_trains_in_its_processes(root, capsys):
    spec = tiny_spec(root, runs={"mp": {"base": "multipark_cpu"}}, tables={"V": {"rows": {"full": "mp"}}})
    spec["common"] = {**spec["common"], "processes": 2, "batch_size": 1}
    out = root / "out"
    code, stdout, err = run_cli(capsys, "benchmark", "--config", write_spec(root, spec), "--out", out, "--train-only",
                                "--no-progress")
    assert code == 0, err
    mp = out / "runs" / "mp"
    assert "starting 2 data-parallel training processes" in stdout
    assert (mp / "final.pt").exists() and (mp / "benchmark_config.yaml").exists()
    assert [int(r["step"]) for r in csv.DictReader((mp / "train.csv").open())] == [1, 2, 3, 4, 5]
    assert yaml.safe_load((mp / "config.yaml").read_text())["processes"] == 2


def test_a_camera_run_starts_from_its_raster_runs_weights(root, capsys):
    import torch

    from tests.camera_helpers import write_tiny_rig

    rig = write_tiny_rig(root)
    camera = {"model.input_mode": "camera", "model.camera_rig": str(rig), "model.camera_channels": [8, 8, 16],
              "model.camera_features": 8}
    spec = tiny_spec(root, runs={"mp": {"base": "multipark_cpu"},
                                 "mp_cam": {"base": "multipark_cpu", "overrides": camera, "init_from_run": "mp"},
                                 "mp_cam_fresh": {"base": "multipark_cpu", "overrides": camera}},
                     tables={"Ic": {"rows": {"MultiPark": "mp_cam", "fresh": "mp_cam_fresh"}}})
    path, out = write_spec(root, spec), root / "out"
    code, stdout, err = run_cli(capsys, "benchmark", "--config", path, "--out", out, "--runs", "mp_cam",
                                "--train-only", "--no-progress")
    assert code == 0, err
    assert "mp_cam starts from mp's weights: training mp first" in stdout  # mp is in no table of this call
    assert f"init_from {out / 'runs' / 'mp' / 'final.pt'}:" in stdout
    assert (out / "runs" / "mp" / "final.pt").exists() and (out / "runs" / "mp_cam" / "final.pt").exists()
    assert not (out / "runs" / "mp_cam_fresh").exists()  # same config, no donor: another run
    import re

    copied = re.search(r"init_from \S+/mp/final\.pt: (\d+) tensors copied, (\d+) of another shape", stdout)
    assert copied and int(copied.group(1)) > 0 and int(copied.group(2)) > 0  # decoder taken; the first conv fresh
    donor = torch.load(out / "runs" / "mp" / "final.pt", weights_only=False)["model"]
    recorded = yaml.safe_load((out / "runs" / "mp_cam" / "config.yaml").read_text())
    assert recorded["init_from"] == str((out / "runs" / "mp" / "final.pt").resolve()) and donor
    # the donor changed since: the camera run trained from its old weights is refused, not reused
    changed = tiny_spec(root, runs={"mp": {"base": "multipark_cpu", "overrides": {"loss.w_waypoint": 2.0}},
                                    "mp_cam": {"base": "multipark_cpu", "overrides": camera, "init_from_run": "mp"}},
                        tables={"Ic": {"rows": {"MultiPark": "mp_cam"}}})
    (out / "runs" / "mp").rename(root / "mp_moved")  # the donor's own folder moved away, as its refusal says
    code, _, err = run_cli(capsys, "benchmark", "--config", write_spec(root, changed, "changed.yaml"), "--out", out,
                           "--train-only", "--no-progress")
    assert str(out / "runs" / "mp_cam") in assert_one_line_error(code, err)
    from multipark.benchmark.layout import Layout
    from multipark.benchmark.report import _budget_lines
    from multipark.benchmark.runs import resolve_runs
    from multipark.benchmark.spec import load_spec

    loaded = load_spec(path)
    runs = resolve_runs(loaded)
    assert runs["mp_cam"] is not runs["mp_cam_fresh"] and runs["mp_cam"].fingerprint != runs["mp_cam_fresh"].fingerprint
    lines = "\n".join(_budget_lines(loaded, list(dict.fromkeys(runs.values())), Layout(out)))
    assert "(started from `mp`'s weights)" in lines


@pytest.mark.parametrize("runs, words", [
    ({"mp": {"base": "multipark_cpu", "init_from_run": "nope"}}, ["runs.mp.init_from_run", "unknown run 'nope'"]),
    ({"a": {"base": "multipark_cpu"}, "b": {"base": "multipark_cpu", "init_from_run": "a", "from_run": "x"}},
     ["runs.b", "from_run and init_from_run together"]),
    ({"a": {"base": "multipark_cpu", "from_run": "x"}, "b": {"base": "multipark_cpu", "from_run": "y"}},
     ["runs.b.from_run", "different finished folders"]),
    ({"a": {"base": "multipark_cpu"}, "b": {"base": "multipark_cpu", "init_from_run": "a",
                                            "overrides": {"init_from": "w.pt"}}}, ["runs.b.init_from_run", "init_from"]),
    ({"a": {"base": "multipark_cpu", "init_from_run": "b"}, "b": {"base": "multipark_cpu", "init_from_run": "a"}},
     ["runs.a.init_from_run", "a -> b -> a"]),
])
def test_runs_that_start_from_unknown_or_each_other_are_refused(root, capsys, runs, words):
    spec = tiny_spec(root, runs=runs, tables={"V": {"rows": {"x": next(iter(runs))}}})
    code, _, err = run_cli(capsys, "benchmark", "--config", write_spec(root, spec), "--out", root / "out", "--no-progress")
    line = assert_one_line_error(code, err)
    for w in words:
        assert w in line, line
