"""Bad input on every verb: exit code 2 and one line on stderr, never a traceback.

Every case here fails before any real work starts (no training, datasets of one scene), so the
file runs in a few seconds. Each test runs in its own temporary working directory, and every
training config names its dataset directories there.
"""

import pytest
import torch
import yaml

from tests.helpers import assert_one_line_error, write_scene_and_plans
from tests.helpers import run_cli as run

TINY_MODEL = {"encoder_channels": [4, 8, 8], "d_model": 16, "n_heads": 2, "n_dec_layers": 1, "ffn_dim": 32}
TINY_DATASET = {"scenes": 1, "seed": 5, "shard_size": 1, "expert_time_limit": 1.0,
                "difficulty_mix": {"normal": 1.0}, "type_mix": {"perpendicular": 1.0}}


def fails(capsys, *argv) -> str:
    """Run a command that must be refused; returns its one stderr line."""
    code, _, err = run(capsys, *argv)
    return assert_one_line_error(code, err)


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # relative default paths (runs/...) land in the test's folder


@pytest.fixture
def files(tmp_path):
    """A scene file, its plan file, an empty scene file, a text file and a folder."""
    s, p = write_scene_and_plans(tmp_path)
    empty = tmp_path / "empty.json"
    empty.write_text('{"version": 1, "scenes": []}')
    text = tmp_path / "notes.txt"
    text.write_text("hello\n")
    folder = tmp_path / "folder"
    folder.mkdir()
    return {"scenes": s, "plans": p, "empty": empty, "text": text, "dir": folder}


def _tiny_train_config(**kw) -> dict:
    from multipark.training.config import TrainConfig

    cfg = TrainConfig(model=dict(TINY_MODEL), progress=False)
    d = cfg.to_dict()
    d.update(kw)
    return d


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    """Untrained weights of a tiny model, in the exported layout (model + config)."""
    from multipark.model.build import build_model
    from multipark.training.config import TrainConfig

    cfg = TrainConfig.from_dict(_tiny_train_config())
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    torch.save({"format": 1, "model": build_model(cfg.model).state_dict(), "config": cfg.to_dict(), "step": 0},
               path)
    return path


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    """A one-scene dataset directory and the recipe it was built from."""
    from multipark.dataset.config import DatasetConfig
    from multipark.dataset.engine import build_dataset

    root = tmp_path_factory.mktemp("data")
    recipe = root / "tiny.yaml"
    recipe.write_text(yaml.safe_dump(TINY_DATASET))
    build_dataset(root / "train", DatasetConfig(**TINY_DATASET), progress=False)
    return root / "train", recipe


def _yaml(path, obj) -> str:
    path.write_text(obj if isinstance(obj, str) else yaml.safe_dump(obj))
    return str(path)


# --- scenes, show, expert, plan, evaluate: files


def test_an_empty_scene_file_is_refused_by_every_verb_that_reads_scenes(capsys, files, tiny_checkpoint):
    e = files["empty"]
    for argv in (["show", e, "--out", "x.png"], ["expert", e, "--out", "p.json", "--no-progress"],
                 ["plan", e, "--out", "p.json", "--checkpoint", tiny_checkpoint, "--no-progress"],
                 ["evaluate", e, files["plans"]]):
        assert "holds no scenes" in fails(capsys, *argv), argv
    assert not (files["dir"].parent / "p.json").exists()


def test_an_empty_scene_file_with_an_empty_plan_file_is_refused(capsys, files, tmp_path):
    plans = tmp_path / "none.json"
    plans.write_text('{"version": 1, "planner": "x", "plans": []}')
    assert "holds no scenes" in fails(capsys, "evaluate", files["empty"], plans)


@pytest.mark.parametrize("verb", ["scenes", "show", "expert", "plan", "evaluate"])
def test_output_that_is_a_folder_or_in_a_missing_folder(capsys, files, verb):
    s = files["scenes"]
    lead = {"scenes": ["scenes", "--difficulty", "normal", "--count", "1"], "show": ["show", s],
            "expert": ["expert", s], "plan": ["plan", s], "evaluate": ["evaluate", s, files["plans"]]}[verb]
    assert "is a directory" in fails(capsys, *lead, "--out", files["dir"])
    assert "does not exist" in fails(capsys, *lead, "--out", files["dir"] / "missing" / "x.json")


def test_output_folder_that_refuses_files(capsys, files, monkeypatch):
    import multipark.io.atomic

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(multipark.io.atomic.tempfile, "mkstemp", refuse)
    for argv in (["scenes", "--difficulty", "normal", "--count", "1", "--out", "s.json"],
                 ["evaluate", files["scenes"], files["plans"], "--out", "m.json", "--no-progress"]):
        assert "cannot write there: Permission denied" in fails(capsys, *argv)


def test_missing_and_malformed_inputs(capsys, files, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    for argv in (["show", "missing.json", "--out", "x.png"], ["expert", bad, "--out", "p.json"],
                 ["plan", bad, "--out", "p.json"], ["evaluate", files["scenes"], bad],
                 ["show", files["scenes"], "--plans", bad, "--out", "x.png"]):
        line = fails(capsys, *argv)
        assert "no such file" in line or "malformed JSON" in line


def test_show_index_out_of_range(capsys, files):
    assert "out of range" in fails(capsys, "show", files["scenes"], "--index", "1", "--out", "x.png")
    fails(capsys, "show", files["scenes"], "--index", "-1", "--out", "x.png")


# --- plan: checkpoints


def test_plan_refuses_what_is_not_a_checkpoint(capsys, files, tmp_path, tiny_checkpoint):
    s = files["scenes"]
    torch.save(torch.zeros(3), tmp_path / "tensor.pt")
    torch.save({"model": {}, "config": 3}, tmp_path / "intconfig.pt")
    torch.save({"model": {}, "config": {"model": {"n_heads": 0}}}, tmp_path / "zeroheads.pt")
    state = torch.load(tiny_checkpoint, weights_only=False)
    state["model"] = {"x": torch.zeros(1)}
    torch.save(state, tmp_path / "otherweights.pt")
    cases = {files["text"]: "not a MultiPark checkpoint", s: "not a MultiPark checkpoint",
             files["dir"]: "is a directory", tmp_path / "missing.pt": "no such checkpoint",
             tmp_path / "tensor.pt": "not a MultiPark checkpoint", tmp_path / "intconfig.pt": "not a MultiPark",
             tmp_path / "zeroheads.pt": "n_heads", tmp_path / "otherweights.pt": "do not fit"}
    for ckpt, reason in cases.items():
        line = fails(capsys, "plan", s, "--out", "p.json", "--checkpoint", ckpt, "--no-progress")
        assert reason in line and str(ckpt) in line, line
    assert not (tmp_path / "p.json").exists()


def test_plan_bad_options(capsys, files):
    for opt in (["--method", "foo"], ["--top-k", "0"], ["--threads", "-1"]):
        fails(capsys, "plan", files["scenes"], "--out", "p.json", *opt)


# --- dataset, suites


@pytest.mark.parametrize("text, field", [
    ("scenes: two\n", "scenes"),
    ("scenes: 2.5\n", "scenes"),
    ("scenes: true\n", "scenes"),
    ("scenes: -3\n", "scenes"),
    ("scenes: 1\nseed: -1\n", "seed"),
    ("scenes: 1\nseed: 1000\n", "seed"),
    ("scenes: 1\nalong_starts: 1.5\n", "along_starts"),
    ("scenes: 1\nshift_starts: maybe\n", "shift_starts"),
    ("scenes: 1\nexpert_time_limit: '5'\n", "expert_time_limit"),
    ("scenes: 1\ndifficulty_mix: {hard: 1}\n", "difficulty_mix"),
    ("scenes: 1\ndifficulty_mix: {normal: .nan}\n", "difficulty_mix"),
    ("scenes: 1\ndifficulty_mix: {normal: true}\n", "difficulty_mix"),
    ("scenes: 1\ndifficulty_mix: 3\n", "difficulty_mix"),
    ("dataset:\n  scenes: 1\n  colour: red\n", "colour"),
])
def test_dataset_config_values(capsys, tmp_path, text, field):
    line = fails(capsys, "dataset", "--out", "d", "--config", _yaml(tmp_path / "d.yaml", text), "--no-progress")
    assert f"'{field}'" in line, line
    assert not (tmp_path / "d" / "dataset.json").exists()


def test_dataset_config_files(capsys, tmp_path, files):
    (tmp_path / "bin.yaml").write_bytes(b"\xff\xfe\x00junk")
    for cfg, reason in ((tmp_path / "missing.yaml", "no such file"), (files["dir"], "is a directory"),
                        (_yaml(tmp_path / "bad.yaml", "dataset: [1, 2\n"), "malformed YAML at line"),
                        (_yaml(tmp_path / "list.yaml", "- 1\n"), "expected a mapping"),
                        (tmp_path / "bin.yaml", "cannot read")):
        assert reason in fails(capsys, "dataset", "--out", "d", "--config", cfg)


def test_dataset_arguments(capsys, files):
    for opt in (["--shards", "5:2"], ["--shards", "x"], ["--shards", "1:1"], ["--shards", "1:2:3"],
                ["--scenes", "0"], ["--scenes", "-3"], ["--seed", "-1"], ["--workers", "0"]):
        fails(capsys, "dataset", "--out", "d", *opt)
    assert "outside 0:1" in fails(capsys, "dataset", "--out", "d", "--scenes", "1", "--shards", "1:2")
    assert "not a directory" in fails(capsys, "dataset", "--out", files["text"], "--scenes", "1")
    assert "not a directory" in fails(capsys, "dataset", "--out", files["text"] / "sub", "--scenes", "1")


def test_dataset_directory_of_another_config(capsys, tiny_dataset):
    root, recipe = tiny_dataset
    line = fails(capsys, "dataset", "--out", root, "--config", recipe, "--seed", "6")
    assert "another config" in line and "seed" in line
    line = fails(capsys, "dataset", "--out", root, "--config", recipe, "--scenes", "2")
    assert "another config" in line and "scenes" in line


def test_suites_bad_output(capsys, files):
    assert "not a directory" in fails(capsys, "suites", "--out", files["text"], "--count", "1")
    fails(capsys, "suites", "--out", "s", "--count", "0")


# --- train: everything here fails before a dataset is built or a step is trained


def _guarded(tmp_path, **kw) -> dict:
    """A tiny training config whose data cannot be built (so a missed check fails fast too)."""
    data = {"train_dir": str(tmp_path / "train"), "val_dir": str(tmp_path / "val"), "val_scenes": 0,
            "train_dataset": str(tmp_path / "no-recipe.yaml"), "workers": 1}
    data.update(kw.pop("data", {}))
    return {"batch_size": 1000, **kw, "data": data}


@pytest.mark.parametrize("over, reason", [
    ({"batch_size": "big"}, "'batch_size'"),
    ({"model": 3}, "'model'"),
    ({"model": {"d_model": "big"}}, "'model.d_model'"),
    ({"model": {"n_heads": 0}}, "model.n_heads"),
    ({"model": {"n_dec_layers": -1}}, "model.n_dec_layers"),
    ({"model": {"encoder_channels": 3}}, "'model.encoder_channels'"),
    ({"loss": 3}, "'loss'"),
    ({"loss": {"rollout_top_k": 0}}, "rollout_top_k"),
    ({"noise": 3}, "'noise'"),
    ({"noise": {"drop_prob": 2}}, "drop_prob"),
    ({"data": {"kinds": ["full", "foo"]}}, "data.kinds"),
    ({"data": {"workers": "two"}}, "'data.workers'"),
    ({"vehicle": 3}, "'vehicle'"),
    ({"vehicle": {"wheelbase": -1}}, "vehicle.wheelbase"),
    ({"betas": 3}, "'betas'"),
    ({"device": "gpu"}, "device"),
    ({"lr": "fast"}, "'lr'"),
    ({"seed": 1.5}, "'seed'"),
    ({"seed": -1}, "seed"),
    ({"stop_at_step": "x"}, "'stop_at_step'"),
    ({"progress": "maybe"}, "'progress'"),
    ({"ckpt_every": 0}, "ckpt_every"),
    ({"log_every": -1}, "log_every"),
    ({"stage1_steps": -3}, "step counts"),
    ({"colour": "red"}, "colour"),
])
def test_train_config_values(capsys, tmp_path, over, reason):
    cfg = _yaml(tmp_path / "t.yaml", _guarded(tmp_path, **over))
    line = fails(capsys, "train", "--config", cfg, "--out", tmp_path / "run")
    assert reason in line, line
    assert not (tmp_path / "train").exists() and not (tmp_path / "run").exists()


def test_train_config_files(capsys, tmp_path, files):
    (tmp_path / "bin.yaml").write_bytes(b"\xff\xfe\x00junk")
    for cfg, reason in (("missing.yaml", "no such config file"), (files["dir"], "is a directory"),
                        (_yaml(tmp_path / "bad.yaml", "model: [1, 2\n"), "malformed YAML at line"),
                        (_yaml(tmp_path / "list.yaml", "- 1\n"), "expected a mapping"),
                        (tmp_path / "bin.yaml", "cannot read")):
        assert reason in fails(capsys, "train", "--config", cfg)


def test_train_dataset_recipe(capsys, tmp_path):
    for recipe, reason in (("missing.yaml", "no such config file"), ("scenes: -3\n", "'scenes'"),
                           ("difficulty_mix: {hard: 1}\n", "'difficulty_mix'"), ("seed: 1000\n", "reserved")):
        path = tmp_path / "missing.yaml" if recipe == "missing.yaml" else _yaml(tmp_path / "r.yaml", recipe)
        cfg = _yaml(tmp_path / "t.yaml", _guarded(tmp_path, data={"train_dataset": str(path)}))
        assert reason in fails(capsys, "train", "--config", cfg, "--out", tmp_path / "run")
    assert not (tmp_path / "train").exists()


def test_train_output_paths(capsys, tmp_path, files):
    cfg = _yaml(tmp_path / "t.yaml", _guarded(tmp_path))
    assert "not a directory" in fails(capsys, "train", "--config", cfg, "--out", files["text"])
    assert "not a directory" in fails(capsys, "train", "--config", cfg, "--out", files["text"] / "run")
    assert "is a directory" in fails(capsys, "train", "--config", cfg, "--export", files["dir"])
    assert "does not exist" in fails(capsys, "train", "--config", cfg, "--export", tmp_path / "no" / "w.pt")
    fails(capsys, "train", "--config", cfg, "--threads", "0")


def test_train_dataset_directories(capsys, tmp_path, files, tiny_dataset):
    root, recipe = tiny_dataset
    other = _yaml(tmp_path / "other.yaml", {**yaml.safe_load(recipe.read_text()), "seed": 6})
    for data, reason in (({"train_dataset": other, "train_dir": str(root)}, "another config"),
                         ({"train_dataset": str(recipe), "train_dir": str(files["text"])}, "not a directory"),
                         ({"train_dataset": str(recipe), "train_dir": str(tmp_path / "t"),
                           "val_dir": str(tmp_path / "t"), "val_scenes": 1}, "need their own"),
                         ({"train_dataset": str(recipe), "train_dir": str(root), "val_dir": str(root.parent),
                           "val_scenes": 1}, "no dataset manifest")):
        cfg = _yaml(tmp_path / "t.yaml", _guarded(tmp_path, data=data))
        assert reason in fails(capsys, "train", "--config", cfg, "--out", tmp_path / "run")
    assert not (tmp_path / "t").exists()


def test_train_refuses_fewer_items_than_a_batch(capsys, tmp_path, tiny_dataset):
    root, recipe = tiny_dataset
    cfg = _yaml(tmp_path / "t.yaml", _guarded(tmp_path, data={"train_dataset": str(recipe), "train_dir": str(root)}))
    assert "fewer than one global batch" in fails(capsys, "train", "--config", cfg, "--out", tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_train_resume_from_what_is_no_training_checkpoint(capsys, tmp_path, tiny_checkpoint):
    cfg = _yaml(tmp_path / "t.yaml", _guarded(tmp_path))
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "last.pt").write_text("hello\n")
    assert "not a MultiPark checkpoint" in fails(capsys, "train", "--config", cfg, "--out", run_dir, "--resume")
    state = torch.load(tiny_checkpoint, weights_only=False)
    torch.save(state, run_dir / "last.pt")  # exported weights: no optimizer state
    assert "holds no training state" in fails(capsys, "train", "--config", cfg, "--out", run_dir, "--resume")
    state.update(optimizer={}, scheduler={}, rng=[])
    torch.save(state, run_dir / "last.pt")  # the tiny model, resumed with the default one
    msg = fails(capsys, "train", "--config", cfg, "--out", run_dir, "--resume")
    assert "another config" in msg, msg


# --- demo


def test_demo_bad_arguments(capsys, files):
    fails(capsys, "demo", "--seed", "-1", "--out", "d")
    fails(capsys, "demo", "--seed", "x", "--out", "d")
    assert "cannot create" in fails(capsys, "demo", "--out", files["text"])
