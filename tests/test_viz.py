"""Scene pictures: PNGs are written, and drawing leaves matplotlib's backend to whoever imports the package."""

import os
import subprocess
import sys
from pathlib import Path

from multipark.viz import save_scene_grid_png, save_scene_png
from tests.helpers import simple_scene, straight_plan

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

# Picks a backend other than Agg, imports the package and draws: the backend must stay, and pyplot must
# not have been imported. Run apart, so no other test has imported matplotlib first.
PROBE = """
import sys
from pathlib import Path

import matplotlib

matplotlib.use("svg")
import multipark.viz.scene_plot as sp
from tests.helpers import simple_scene, straight_plan

assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
scene = simple_scene()
sp.save_scene_png(Path(sys.argv[1]), scene, straight_plan(scene))
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
assert "matplotlib.pyplot" not in sys.modules
print("backend kept")
"""


def _is_png(path: Path) -> bool:
    return path.is_file() and path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG_MAGIC


def test_import_and_drawing_keep_the_backend(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    out = tmp_path / "scene.png"
    r = subprocess.run([sys.executable, "-c", PROBE, str(out)], capture_output=True, text=True, env=env, cwd=ROOT,
                       timeout=120)
    assert r.returncode == 0 and "backend kept" in r.stdout, r.stderr
    assert _is_png(out)


def test_pngs_are_written(tmp_path):
    scene = simple_scene()
    plan = straight_plan(scene)
    one = tmp_path / "one.png"
    save_scene_png(one, scene, plan)
    grid = tmp_path / "grid.png"
    save_scene_grid_png(grid, [scene, scene, scene, scene], [plan, None, plan, None], cols=3, titles=list("abcd"))
    assert _is_png(one) and _is_png(grid)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.png", "one.png"]  # no temporary file left
