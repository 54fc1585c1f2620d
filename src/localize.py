"""Localise a LiDAR submap and/or a camera image against a place index.

    python src/localize.py --index logs/index/synthetic_test --cloud query.bin --image query.png -k 5
    python src/localize.py --index ... --cloud query.bin --runtime onnx     # the export of src/export.py (ONNX Runtime)
    python src/localize.py --index ... --cloud query.bin --verify           # and the query's metric pose, confidence

The cloud is a submap in the PointNetVLAD representation (.bin float64 N x 3, .npy or .ply, in [-1, 1]);
with one sensor only, the model answers with that sensor's descriptor. A cloud whose point count or
spread is not that of the submaps the model was trained on (e.g. a float32 file) is refused.
"""

import argparse
import json
import sys

from minklocpp.data.formats import DataFormatError
from minklocpp.localization import IndexMismatchError, Localizer, read_query_cloud
from minklocpp.localization.verify import query_metric, verify_matches


def main(argv: list[str] | None = None) -> int:
    """The command line (``argv``: the arguments after the script's name; default ``sys.argv[1:]``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--index", required=True, help="a directory written by src/index.py")
    ap.add_argument("--cloud", help="query submap (.bin / .npy / .ply)")
    ap.add_argument("--image", help="query image (.png / .jpg, RGB)")
    ap.add_argument("-k", type=int, default=5, help="number of matches (default 5)")
    ap.add_argument("--ckpt", help="the checkpoint, if not where the index says")
    ap.add_argument(
        "--runtime",
        choices=["torch", "onnx"],
        default="torch",
        help="onnx: the network's ONNX export (<run>/export/onnx, or --export) run with ONNX Runtime",
    )
    ap.add_argument("--export", help="the export folder, if not <run>/export/onnx")
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ap.add_argument(
        "--no-input-check",
        action="store_true",
        help="accept a cloud whose point count or spread differs from the submaps the model was trained on",
    )
    ap.add_argument(
        "--verify",
        action="store_true",
        help="register the matches onto the query cloud: its pose in the map and a confidence (docs/verification.md)",
    )
    ap.add_argument(
        "--map",
        help="with --verify: where the index's submaps and their metric files are (default: the "
        "folder src/index.py recorded)",
    )
    ap.add_argument(
        "--query-scale",
        type=float,
        help="with --verify: metres per unit of a query without a metric file beside it (a nominal scale)",
    )
    args = ap.parse_args(argv)
    if not args.cloud and not args.image:
        ap.error("give --cloud, --image or both")
    if args.verify and not args.cloud:
        ap.error("--verify registers clouds: give --cloud")
    try:
        loc = Localizer.load(args.index, args.ckpt, runtime=args.runtime, export_dir=args.export)
        res = loc.localize(cloud=args.cloud, image=args.image, k=args.k, check_input=not args.no_input_check)
        verified = None
        if args.verify:
            root = args.map or loc.index.meta.get("cloud_root")
            if not root:
                raise ValueError(
                    f"{args.index}: the index records no folder of its submaps (built before --verify); "
                    "pass --map or rebuild it with src/index.py"
                )
            verified = verify_matches(
                res.matches, read_query_cloud(args.cloud), query_metric(args.cloud, args.query_scale), root
            )
    except (DataFormatError, IndexMismatchError, FileNotFoundError, ValueError) as e:
        print(f"localize: {e}", file=sys.stderr)
        return 1
    if args.json:
        doc = {"used": res.used, "matches": [m.__dict__ for m in res.matches]}
        if verified is not None:
            doc["verify"] = verified.to_dict()
        print(json.dumps(doc, indent=2))
        return 0
    print(f"descriptor used: {res.used}")
    print(f"{'rank':>4} {'northing':>14} {'easting':>13} {'distance':>9}  run / file")
    for m in res.matches:
        print(f"{m.rank:>4} {m.position[0]:14.2f} {m.position[1]:13.2f} {m.distance:9.4f}  {m.run} / {m.rel_path}")
    if verified is not None:
        a = verified.answer
        if a.verified:
            print(
                f"pose: northing {verified.northing:.2f}  easting {verified.easting:.2f}  heading "
                f"{verified.heading_deg:.1f} deg  "
                f"(verified on match {a.candidate + 1}, confidence {a.confidence:.2f})"
            )
        else:
            print(f"pose: unverified ({a.reason}); the answer is the best match's position, without a pose")
    return 0


if __name__ == "__main__":
    sys.exit(main())
