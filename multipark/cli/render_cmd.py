"""``multipark render``: each scene's camera images and their stitched bird's-eye (IPM) image as PNGs."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from multipark.cli.args import nonneg_int
from multipark.io.atomic import check_folder_writable


def add_parser(sub) -> None:
    p = sub.add_parser("render", help="render each scene's camera images and their bird's-eye (IPM) image",
                       description="Ray-cast the rig's camera images of every scene from its start pose and stitch "
                                   "them onto the BEV grid by inverse perspective mapping. Writes DIR/SCENE_ID/"
                                   "CAMERA.png for each camera, DIR/SCENE_ID/ipm.png, and DIR/rig.json (the rig "
                                   "used). The look (light, exposure, colours, noise) is drawn per scene from "
                                   "--seed and the scene's index: the same command writes the same images.")
    p.add_argument("scenes", help="scene file (.json)")
    p.add_argument("--out", required=True, help="output folder (created when missing)")
    p.add_argument("--rig", default="default",
                   help="camera rig file (.yaml or .json) or a packaged rig: default (four 160x96 fisheye "
                        "cameras), paper (960x640) (default: default)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of the per-scene look (default: 0)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(run=run)


def folder_names(ids: list[str]) -> list[str]:
    """One folder name per scene id: unsafe characters replaced by ``_``, repeats numbered."""
    out, seen = [], set()
    for sid in ids:
        base = re.sub(r"[^A-Za-z0-9._-]", "_", sid).lstrip(".") or "scene"
        name, k = base, 1
        while name in seen:
            k += 1
            name = f"{base}-{k}"
        seen.add(name)
        out.append(name)
    return out


def run(args) -> int:
    import numpy as np
    from tqdm import tqdm

    from multipark.camera.ipm import build_ipm, stitch
    from multipark.camera.png import write_png
    from multipark.camera.renderer import Renderer
    from multipark.camera.rig import load_rig
    from multipark.io.atomic import write_json_atomic
    from multipark.io.errors import InputError
    from multipark.io.scene_io import read_scenes

    out = check_folder_writable(args.out)
    rig = load_rig(args.rig)
    if "ipm" in rig.names:
        raise InputError("the name 'ipm' is taken by the bird's-eye image, rename the camera",
                         file=str(args.rig), field=f"cameras[{rig.names.index('ipm')}].name")
    scenes = read_scenes(args.scenes, require_scenes=True)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create the folder: {e.strerror or e}", file=str(out)) from None
    write_json_atomic(out / "rig.json", rig.to_dict(), indent=1)
    renderer = Renderer(rig)
    ipm = build_ipm(rig)
    names = folder_names([s.id for s in scenes])
    for k, (scene, name) in enumerate(tqdm(list(zip(scenes, names)), desc="render", unit="scene",
                                           disable=args.no_progress)):
        images = renderer.render(scene, np.random.default_rng([args.seed, k]))
        folder = Path(out) / name
        try:
            folder.mkdir(exist_ok=True)
        except OSError as e:
            raise InputError(f"cannot create the folder: {e.strerror or e}", file=str(folder)) from None
        for cam, img in images.items():
            write_png(folder / f"{cam}.png", img)
        write_png(folder / "ipm.png", stitch(images, ipm))
    sys.stdout.write(f"rendered {len(scenes)} scenes x {len(rig.cameras)} cameras; "
                     f"wrote {out}\n")
    return 0
