"""``pipeline data synth``: render the synthetic street world into KITTI object, depth-completion and odometry
trees, or (``--preset indoor``) the synthetic indoor world into Ma's NYUv2 layout."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(groups) -> None:
    from pipeline.synth.presets import INDOOR_PRESETS, PRESETS

    p = groups["data"].add_parser(
        "synth", help="render the synthetic world into KITTI layouts (object, depth completion, odometry) or, "
        "with --preset indoor, into Ma's NYUv2 layout",
        description="Ray-cast a procedural street world (open3d RaycastingScene, CPU) into the files KITTI ships: "
        "object/ (with SIMULATED 2D detections), depth_completion/ (sparse, semi-dense and dense depth) and "
        "odometry/. With --preset indoor: procedural rooms as RGB-D frames in Ma's NYUv2 layout "
        "(train/ and val/ <room>/<n>.h5, dense depth). The run writes into OUT.partial and renames it to OUT when "
        "complete; a killed run resumes.")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--preset", default="default", choices=[*PRESETS, *INDOOR_PRESETS],
                   help="how much to render (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="world seed; one seed gives identical files (default 0)")
    p.add_argument("--trajectory", type=Path, default=None, metavar="FILE",
                   help="KITTI pose file whose first frames sequence 00 follows (e.g. poses/00.txt)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--parts", default="object,odometry", metavar="LIST",
                   help="what to render: object (object/ and depth_completion/, the drives), odometry (the "
                   "sequences), or both (default %(default)s); a part added later joins the finished tree (street presets "
                   "only; the indoor preset ignores it). seq02 (a highway) and seq03 (a residential loop) are "
                   "sequences rendered only when named here or when a SLAM command asks for them")
    p.add_argument("--force", action="store_true", help="re-render even if OUT holds a finished tree")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.synth.presets import INDOOR_PRESETS

    if args.preset in INDOOR_PRESETS:
        return run_indoor(args)
    from pipeline.synth import render_world

    res = render_world(args.out, preset=args.preset, seed=args.seed, trajectory=args.trajectory,
                       workers=args.workers, force=args.force, parts=args.parts)
    st, c = res.stats, res.counts
    what = "up to date" if res.reused else f"rendered in {res.seconds:.1f} s"
    held = [f"{c['object_train']} + {c['object_val']} object frames"] if "object_train" in c else []
    if "odometry_frames" in c:
        held.append(f"{c['odometry_sequences']} sequences ({c['odometry_frames']} frames)")
    held += [f"sequence {k[3:5]} ({v} frames)" for k, v in sorted(c.items()) if k.startswith("seq") and k.endswith("_frames")]
    print(f"{res.root}: synthetic world {what}: {', '.join(held)}")
    if st.get("points"):
        print(f"  points per scan {st['points']['mean']:.0f}, sparse density {100 * st['sparse_density']['mean']:.2f} %, "
              f"ground truth {100 * st['groundtruth_density']['mean']:.2f} %, "
              f"penetration {100 * st['penetration_share']['mean']:.2f} % of sparse pixels")
    return 0


def run_indoor(args: argparse.Namespace) -> int:
    from pipeline.errors import DataError
    from pipeline.synth.indoor_writers import render_indoor

    if args.trajectory is not None:
        raise DataError("--trajectory applies to the street presets, not to the indoor world", args.trajectory)
    res = render_indoor(args.out, preset=args.preset, seed=args.seed, workers=args.workers, force=args.force)
    c, st = res.counts, res.stats
    what = "up to date" if res.reused else f"rendered in {res.seconds:.1f} s"
    print(f"{res.root}: synthetic indoor world (NYUv2 layout, not NYUv2) {what}: {c['train_frames']} train frames "
          f"({c['train_rooms']} rooms) + {c['val_frames']} val frames ({c['val_rooms']} rooms)")
    print(f"  depth {st['depth_min']['min']:.2f}-{st['depth_max']['max']:.2f} m (mean {st['depth_mean']['mean']:.2f} m), "
          f"ORB keypoints per frame {st['orb']['mean']:.0f}")
    return 0
