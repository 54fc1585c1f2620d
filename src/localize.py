"""Localise a LiDAR submap and/or a camera image against a place index.

    python src/localize.py --index logs/index/synthetic_test --cloud query.bin --image query.png -k 5
    python src/localize.py --index ... --cloud query.bin --runtime onnx     # the export of src/export.py (ONNX Runtime)

The cloud is a submap in the PointNetVLAD representation (.bin float64 N x 3, .npy or .ply, in [-1, 1]);
with one sensor only, the model answers with that sensor's descriptor. A cloud whose point count or
spread is not that of the submaps the model was trained on (e.g. a float32 file) is refused.
"""

import argparse
import json
import sys

from minklocpp.data.formats import DataFormatError
from minklocpp.localization import IndexMismatchError, Localizer


def main(argv: list[str] | None = None) -> int:
    """The command line (``argv``: the arguments after the script's name; default ``sys.argv[1:]``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--index", required=True, help="a directory written by src/index.py")
    ap.add_argument("--cloud", help="query submap (.bin / .npy / .ply)")
    ap.add_argument("--image", help="query image (.png / .jpg, RGB)")
    ap.add_argument("-k", type=int, default=5, help="number of matches (default 5)")
    ap.add_argument("--ckpt", help="the checkpoint, if not where the index says")
    ap.add_argument("--runtime", choices=["torch", "onnx"], default="torch",
                    help="onnx: the network's ONNX export (<run>/export/onnx, or --export) run with ONNX Runtime")
    ap.add_argument("--export", help="the export folder, if not <run>/export/onnx")
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ap.add_argument("--no-input-check", action="store_true",
                    help="accept a cloud whose point count or spread differs from the submaps the model was trained on")
    args = ap.parse_args(argv)
    if not args.cloud and not args.image:
        ap.error("give --cloud, --image or both")
    try:
        loc = Localizer.load(args.index, args.ckpt, runtime=args.runtime, export_dir=args.export)
        res = loc.localize(cloud=args.cloud, image=args.image, k=args.k, check_input=not args.no_input_check)
    except (DataFormatError, IndexMismatchError, FileNotFoundError, ValueError) as e:
        print(f"localize: {e}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps({"used": res.used, "matches": [m.__dict__ for m in res.matches]}, indent=2))
        return 0
    print(f"descriptor used: {res.used}")
    print(f"{'rank':>4} {'northing':>14} {'easting':>13} {'distance':>9}  run / file")
    for m in res.matches:
        print(f"{m.rank:>4} {m.position[0]:14.2f} {m.position[1]:13.2f} {m.distance:9.4f}  {m.run} / {m.rel_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
