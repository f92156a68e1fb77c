"""``pipeline slam vocab``: build a DBoW2 ORB vocabulary from images (hierarchical k-medians)."""

from __future__ import annotations

import argparse
import glob
import sys
from pathlib import Path


def register(groups) -> None:
    from slam.vocabulary import DEFAULT_K, DEFAULT_LEVELS, ORBSLAM_LEVELS_UP

    p = groups["slam"].add_parser(
        "vocab", help="build a DBoW2 ORB vocabulary (ORBvoc.txt format) from images",
        description="Extract ORB descriptors from the images matching GLOB and cluster them by hierarchical "
        "k-medians (Hamming distance) into a DBoW2 text vocabulary that ORB-SLAM loads. Nothing is downloaded.")
    p.add_argument("--images", required=True, metavar="GLOB",
                   help="image files (quote the pattern; ** matches folders recursively)")
    p.add_argument("--out", required=True, type=Path, metavar="FILE", help="vocabulary file to write")
    p.add_argument("--k", type=int, default=DEFAULT_K, help="branching factor, 2..20 (default: %(default)s)")
    p.add_argument("--levels", type=int, default=DEFAULT_LEVELS,
                   help=f"tree depth L, 1..10 (default: %(default)s, as ORBvoc.txt; ORB-SLAM matches features under "
                        f"the nodes {ORBSLAM_LEVELS_UP} levels above the words, so L <= {ORBSLAM_LEVELS_UP} leaves one "
                        "node and monocular tracking fails)")
    p.add_argument("--features", type=int, default=2000, help="ORB features per image (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the k-means++ seeding (default: %(default)s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.errors import DataError
    from slam.vocabulary import ORBSLAM_LEVELS_UP, build_vocabulary_from_images, write_vocabulary

    files = sorted(glob.glob(args.images, recursive=True))
    if not files:
        raise DataError("no image matches the pattern", args.images)
    voc = build_vocabulary_from_images(files, k=args.k, levels=args.levels, n_features=args.features,
                                       seed=args.seed, progress=not args.no_progress)
    write_vocabulary(args.out, voc)
    print(f"{args.out}: {voc.n_words} words, {voc.n_nodes - 1} nodes (k {voc.k}, L {voc.levels}) "
          f"from {len(files)} images")
    if voc.bow_index_nodes() < 2:
        print(f"warning: ORB-SLAM matches features by BoW under the nodes {ORBSLAM_LEVELS_UP} levels above the "
              f"words; with L {voc.levels} that is the root alone, and monocular tracking will fail (use "
              f"--levels {ORBSLAM_LEVELS_UP + 2})", file=sys.stderr)
    return 0
