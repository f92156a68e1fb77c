"""ORB-SLAM experiments on KITTI odometry sequences (the paper's section VI-C).

- :mod:`slam.sequence`: export a sequence as RGB-D (16-bit depth PNGs, TUM lists) for a depth source;
- :mod:`slam.settings`: ORB-SLAM3 settings files generated from ``calib.txt``;
- :mod:`slam.vocabulary`: DBoW2 ORB vocabularies built by hierarchical k-medians (never downloaded);
- :mod:`slam.orbslam`: ORB-SLAM3 runs in child processes (:mod:`slam.worker`), per-frame tracking records
  and the trajectory in KITTI's camera-0 frame;
- :mod:`slam.planar`: a textured-plane world with exact images, depth and poses for tests and benchmarks.

This package imports only ``pipeline.kitti``, ``pipeline.errors`` and ``pipeline.fsutil``; ``pyorbslam3`` is
imported only inside the child process.
"""
