"""The child process of one ORB-SLAM run: ``python -m slam.worker JOB.json``.

ORB-SLAM3 ends its process on a bad settings key or vocabulary (``exit(-1)``) and can segfault, so each run
lives in its own process started by :func:`slam.orbslam.run_orbslam`, with stdout and stderr going to the
run's log file. The job file (JSON) names the mode, vocabulary, settings, the frames and the output folder;
the worker writes there, as it goes:

- ``frames.tsv``: one line per tracked frame, flushed at once (a crash keeps what came before): frame index,
  tracking state, ``ok``, ``pose_valid``, tracked map points, track time [s], then the 16 numbers of the
  camera-2 pose in the map (``pose_wc``, row-major; ``nan`` when the pose is not valid);
- ``trajectory_euroc.txt``: ORB-SLAM's final trajectory after shutdown (``SaveTrajectoryEuRoC``: timestamp
  [ns], position, quaternion x y z w; frames of the largest map, lost frames left out);
- ``done.json`` last (atomically): the run finished;
- ``input_error.json`` instead when an input file turned out bad (message and path of the DataError).

Depth PNGs are fed as their raw values (metres x ``depth_map_factor``), which ORB-SLAM divides by
``RGBD.DepthMapFactor``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.kitti.files import read_depth_png, read_image

FRAMES_FILE = "frames.tsv"
TRAJECTORY_FILE = "trajectory_euroc.txt"
DONE_FILE = "done.json"
ERROR_FILE = "input_error.json"
FRAMES_HEADER = "frame\tstate\tok\tpose_valid\tmap_points\ttrack_s\t" + "\t".join(
    f"T{r}{c}" for r in range(4) for c in range(4))


def _check_size(img: np.ndarray, width: int, height: int, path: str) -> None:
    if img.shape[1] != width or img.shape[0] != height:
        raise DataError(f"image is {img.shape[1]}x{img.shape[0]}, the settings say {width}x{height}", path)


def run_job(job: dict) -> int:
    """Track every frame of ``job``; returns the process exit code (0 when the run finished)."""
    import pyorbslam3 as pos

    sensors = {"mono": pos.Sensor.MONOCULAR, "stereo": pos.Sensor.STEREO, "rgbd": pos.Sensor.RGBD}
    mode = job["mode"]
    out = Path(job["out_dir"])
    out.mkdir(parents=True, exist_ok=True)
    width, height = int(job["width"]), int(job["height"])
    factor = float(job.get("depth_map_factor", 256.0))
    pace = bool(job.get("pace", False))
    frames = job["frames"]

    t0 = time.perf_counter()
    print(f"[slam.worker] constructing ORB-SLAM3 ({mode})", flush=True)
    slam = pos.Slam(job["vocabulary"], job["settings"], sensors[mode], use_viewer=False)
    construct_s = time.perf_counter() - t0
    print(f"[slam.worker] constructed in {construct_s:.2f} s; tracking {len(frames)} frames", flush=True)

    try:
        _track_all(slam, mode, frames, out, width, height, factor, pace)
    except BaseException:
        slam.shutdown()  # stop ORB-SLAM's threads, or the interpreter may hang or abort at exit
        raise
    t1 = time.perf_counter()
    slam.shutdown()
    slam.save_trajectory_euroc(str(out / TRAJECTORY_FILE))
    shutdown_s = time.perf_counter() - t1
    write_text_atomic(out / DONE_FILE, json.dumps({"frames": len(frames), "construct_s": construct_s,
                                                    "shutdown_s": shutdown_s}) + "\n")
    print(f"[slam.worker] done ({len(frames)} frames)", flush=True)
    return 0


def _track_all(slam, mode: str, frames: list, out: Path, width: int, height: int, factor: float,
               pace: bool) -> None:
    with open(out / FRAMES_FILE, "w") as log:
        log.write(FRAMES_HEADER + "\n")
        log.flush()
        for k, (index, t, image, second) in enumerate(frames):
            t_frame_start = time.perf_counter()
            img = read_image(image)
            _check_size(img, width, height, image)
            if mode == "rgbd":
                depth = read_depth_png(second)
                _check_size(depth, width, height, second)
                raw = (depth * np.float32(factor)).astype(np.float32)
                tic = time.perf_counter()
                res = slam.track_rgbd(img, raw, float(t))
            elif mode == "stereo":
                right = read_image(second)
                _check_size(right, width, height, second)
                tic = time.perf_counter()
                res = slam.track_stereo(img, right, float(t))
            else:
                tic = time.perf_counter()
                res = slam.track_monocular(img, float(t))
            track_s = time.perf_counter() - tic
            pose = res.pose_wc if res.pose_valid and res.pose_wc is not None else np.full((4, 4), np.nan)
            vals = "\t".join(repr(float(v)) for v in np.asarray(pose, dtype=np.float64).ravel())
            log.write(f"{int(index)}\t{int(res.state)}\t{int(bool(res.ok))}\t{int(bool(res.pose_valid))}\t"
                      f"{int(res.num_tracked_points)}\t{track_s!r}\t{vals}\n")
            log.flush()
            if pace and k + 1 < len(frames):
                # As ORB-SLAM's KITTI examples: wait out the frame period, so that local mapping keeps up.
                period = float(frames[k + 1][1]) - float(t)
                rest = period - (time.perf_counter() - t_frame_start)
                if math.isfinite(rest) and rest > 0:
                    time.sleep(rest)


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m slam.worker JOB.json", file=sys.stderr)
        return 2
    job = json.loads(Path(argv[0]).read_text())
    try:
        return run_job(job)
    except DataError as e:
        # bad input found only here (e.g. an image that does not decode): the parent re-raises it
        print(f"[slam.worker] error: {e}", flush=True)
        write_text_atomic(Path(job["out_dir"]) / ERROR_FILE, json.dumps({"message": e.message, "path": e.path}))
        return 2


if __name__ == "__main__":  # pragma: no cover - run as a child process
    sys.exit(main(sys.argv[1:]))
