"""F-PointNet v1 for the paper's detection experiment (section VI-B): frustums, model, losses, training, inference.

Modules: :mod:`detection.boxes` (heading bins, size clusters, frustum frame <-> camera frame),
:mod:`detection.frustum` (points in 2D boxes from a scan or a depth map, the sparse-first fill policy, typed
frustum sets), :mod:`detection.export` (``.npz`` shards and F-PointNet's pickle layout), :mod:`detection.model`,
:mod:`detection.losses`, :mod:`detection.train`, :mod:`detection.infer`. Imports only ``pipeline.kitti``,
``pipeline.errors`` and ``pipeline.fsutil`` from the project.
"""
