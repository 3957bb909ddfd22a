"""``multipark export``: a checkpoint's network as ONNX graphs and a manifest (multipark.export)."""

from __future__ import annotations

import sys


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="export a checkpoint's network to ONNX (encoder, decoder step, manifest)",
                       description="Write the network of a checkpoint as ONNX graphs into a folder: encoder.onnx "
                                   "(rasters, target pose and, in camera mode, images -> scene tokens, OCC/PSD "
                                   "logits and the decoder's cached cross-attention keys/values) and "
                                   "decoder_step.onnx (one segment step for a batch of chains; ParkingE2E: "
                                   "token_step.onnx, TransParking: stream_step.onnx), with manifest.json (input/output names and shapes, model "
                                   "config, vehicle, rig, opset, versions). Plan with it: multipark plan "
                                   "--runtime onnx --checkpoint DIR. Needs: pip install multipark[onnx].")
    p.add_argument("--checkpoint", help="checkpoint or exported weights; 'default' / 'camera': the shipped "
                                        "raster / camera-mode checkpoint (default: default)")
    p.add_argument("--format", choices=("onnx",), default="onnx", help="export format (default: onnx)")
    p.add_argument("--out", required=True, help="folder to write the graphs and manifest.json into (created)")
    p.add_argument("--opset", type=int, default=17, help="ONNX opset, at least 17 (default: 17)")
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.export.onnx_export import check_out_dir, export_onnx, require_onnx
    from multipark.io.errors import InputError
    from multipark.planner.factory import resolve_checkpoint

    if args.opset < 17:
        raise InputError(f"must be at least 17, got {args.opset}", field="--opset")
    require_onnx()
    path = resolve_checkpoint(args.checkpoint)
    if not path.is_file():
        raise InputError("no such checkpoint", file=str(path))
    check_out_dir(args.out)
    manifest = export_onnx(path, args.out, opset=args.opset)
    files = ", ".join(g["file"] for g in manifest["graphs"].values())
    sys.stdout.write(f"exported {manifest['method']} ({manifest['model'].get('input_mode', 'raster')} mode, opset "
                     f"{manifest['opset']}) to {args.out}: {files}, manifest.json\n")
    return 0
