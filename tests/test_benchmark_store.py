"""The benchmark's store: finished runs and scores kept outside OUT, restored into a new OUT, by content."""

from __future__ import annotations

import shutil

import torch

from tests.helpers import run_cli
from tests.test_benchmark import root, tiny_spec, write_spec  # noqa: F401  (root: the fixture)


def test_weights_digest_names_the_weights_not_the_file(tmp_path):
    from multipark.benchmark.provenance import weights_digest

    model = {"a": torch.arange(6, dtype=torch.float32).reshape(2, 3), "b": torch.ones(2, dtype=torch.bfloat16)}
    full = {"format": 2, "model": model, "config": {"seed": 0}, "step": 5, "optimizer": {"state": {}}}
    torch.save(full, tmp_path / "full.pt")
    torch.save({k: full[k] for k in ("format", "model", "config", "step")}, tmp_path / "slim.pt")
    assert weights_digest(tmp_path / "full.pt") == weights_digest(tmp_path / "slim.pt")
    changed = {**full, "model": {**model, "a": model["a"] + 1e-3}}
    torch.save(changed, tmp_path / "changed.pt")
    assert weights_digest(tmp_path / "changed.pt") != weights_digest(tmp_path / "full.pt")
    torch.save({**full, "step": 6}, tmp_path / "later.pt")
    assert weights_digest(tmp_path / "later.pt") != weights_digest(tmp_path / "full.pt")


def test_a_new_output_folder_is_restored_from_the_store_without_planning_again(root, capsys):  # noqa: F811
    store = root / "store"
    spec = tiny_spec(root, store=str(store))
    spec["runs"] = {"mp": spec["runs"]["mp"], "onlyreg": spec["runs"]["onlyreg"]}
    spec["tables"] = {"I": spec["tables"]["I"]}
    path = write_spec(root, spec)
    out = root / "out"
    code, stdout, err = run_cli(capsys, "benchmark", "--config", path, "--out", out, "--no-progress")
    assert code == 0, err
    assert "Table I: complete" in stdout and "mp kept in" in stdout
    weights = torch.load(store / "runs" / "mp" / "weights.pt", weights_only=True)
    assert "optimizer" not in weights and weights["step"] == 5  # the weights alone
    for run in ("expert", "mp", "onlyreg"):
        for s in ("normal", "complex", "extreme", "dlp"):
            assert (store / "metrics" / run / f"{s}.json").is_file(), (run, s)
    assert (store / "figures" / "plans.json").is_file() and not (store / "plans").exists()
    table = (out / "tables" / "table_I.csv").read_text()

    # another machine: a new OUT, the store only; nothing is trained, planned or scored again
    fresh = root / "elsewhere"
    stale = fresh / "metrics" / "mp" / "normal.json"  # a score of other weights there already: the stored one wins
    stale.parent.mkdir(parents=True)
    stale.write_text('{"benchmark": {"sources": {"scenes": "0", "weights": "0"}}, "scenes": []}')
    code, stdout, err = run_cli(capsys, "benchmark", "--config", path, "--out", fresh, "--no-progress")
    assert code == 0, err
    assert "store: mp restored" in stdout and "Table I: complete" in stdout
    assert not (fresh / "plans").exists()  # every score restored counts: no set planned again
    assert (fresh / "tables" / "table_I.csv").read_text() == table
    assert "pending" not in (fresh / "results.md").read_text().lower()

    # weights that are not the ones the scores were made from make those scores stale: planned again
    shutil.rmtree(fresh)
    w = store / "runs" / "onlyreg" / "weights.pt"
    state = torch.load(w, weights_only=True)
    name = next(k for k, v in state["model"].items() if v.is_floating_point())
    state["model"][name] = state["model"][name] + 0.5
    torch.save(state, w)
    code, stdout, err = run_cli(capsys, "benchmark", "--config", path, "--out", fresh, "--no-train", "--no-progress")
    assert code == 0, err
    assert (fresh / "plans" / "onlyreg" / "normal.json").is_file()  # replanned from the stored weights
    assert not (fresh / "plans" / "mp").exists()  # its scores still stand


def test_a_stored_run_of_another_config_is_not_restored(root, capsys):  # noqa: F811
    store = root / "store"
    spec = tiny_spec(root, store=str(store))
    spec["runs"] = {"onlyreg": spec["runs"]["onlyreg"]}
    spec["tables"] = {"I": {"rows": {"OnlyReg": "onlyreg"}}}
    code, _, err = run_cli(capsys, "benchmark", "--config", write_spec(root, spec), "--out", root / "out",
                           "--train-only", "--no-progress")
    assert code == 0, err
    assert (store / "runs" / "onlyreg" / "weights.pt").is_file()
    spec["budget"] = {**spec["budget"], "stage1_steps": 4}
    code, stdout, err = run_cli(capsys, "benchmark", "--config", write_spec(root, spec), "--out", root / "new",
                                "--train-only", "--no-progress")
    assert code == 0, err
    assert "was trained from another effective config" in stdout and "not restored" in stdout
    assert torch.load(root / "new" / "runs" / "onlyreg" / "final.pt", weights_only=True)["step"] == 6  # its own


def test_an_unfinished_run_kept_with_store_only_resumes_on_another_machine(root, capsys):  # noqa: F811
    import csv

    store = root / "store"
    spec = tiny_spec(root, store=str(store))
    spec["runs"] = {"onlyreg": spec["runs"]["onlyreg"]}
    spec["tables"] = {"I": {"rows": {"OnlyReg": "onlyreg"}}}
    paused = dict(spec, common={**spec["common"], "stop_at_step": 2})
    code, _, err = run_cli(capsys, "benchmark", "--config", write_spec(root, paused, "paused.yaml"), "--out",
                           root / "out", "--train-only", "--no-progress")
    assert code == 0, err
    assert not (store / "runs" / "onlyreg").exists()  # unfinished runs are stored only when asked
    code, stdout, err = run_cli(capsys, "benchmark", "--config", write_spec(root, paused, "paused.yaml"), "--out",
                                root / "out", "--store-only", "--no-progress")
    assert code == 0, err
    assert "onlyreg kept in" in stdout and "unfinished" in stdout
    assert (store / "runs" / "onlyreg" / "last.pt").is_file() and not (store / "runs" / "onlyreg" / "weights.pt").exists()

    code, stdout, err = run_cli(capsys, "benchmark", "--config", write_spec(root, spec), "--out", root / "new",
                                "--train-only", "--no-progress")
    assert code == 0, err
    assert "unfinished run restored" in stdout
    with (root / "new" / "runs" / "onlyreg" / "train.csv").open() as f:
        assert [int(r["step"]) for r in csv.DictReader(f)] == [1, 2, 3, 4, 5]  # steps 1-2 resumed, not redone
    assert (store / "runs" / "onlyreg" / "weights.pt").is_file() and not (store / "runs" / "onlyreg" / "last.pt").exists()


def test_store_only_needs_a_store(root, capsys):  # noqa: F811
    from tests.helpers import assert_one_line_error

    spec = tiny_spec(root)
    code, out, err = run_cli(capsys, "benchmark", "--config", write_spec(root, spec), "--out", root / "out",
                             "--store-only")
    line = assert_one_line_error(code, err)
    assert all(w in line for w in ("bench.yaml", "store", "--store-only")), line
