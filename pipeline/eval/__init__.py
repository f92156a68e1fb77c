"""Evaluators that reproduce the official KITTI devkits (see ``../shared/REFERENCE.md`` section 5).

- :mod:`pipeline.eval.depth`: depth-completion metrics (devkit hole filling, MAE / RMSE / iMAE / iRMSE averaged
  over images) and the DenseLiDAR paper's metrics on arrays (RMSE_GT+, RMSE_Edge, density, KITTI outliers);
- :mod:`pipeline.eval.detection`: KITTI object AP (2D, BEV, 3D, AOS; R40 and R11) with exact rotated IoU;
- :mod:`pipeline.eval.odometry`: the odometry devkit's t_rel / r_rel on evo trajectories, plus evo's APE;
- :mod:`pipeline.eval.plots`: figures (per-length odometry errors, trajectories through evo's plotting).

The numerical cores take and return arrays; the few file-level helpers (``*_dirs``, ``read_*``) only read
inputs through :mod:`pipeline.kitti.files` and evo's file reader, and never write.
"""
