"""The NYUv2 ground floor (indoor study, issue 14): the two layouts users hold, and the evaluation protocols.

- :mod:`pipeline.nyu.files`: HDF5 readers (h5py) for the labelled ``nyu_depth_v2_labeled.mat`` (MATLAB v7.3)
  and for Ma's ``nyudepthv2/{train,val}/<scene>/<n>.h5`` files; frames come out as RGB (480, 640, 3) uint8
  and depth (480, 640) float32 metres, in the Kinect colour camera's image frame (row down, column right);
- :mod:`pipeline.nyu.layouts`: which layout a path holds, and its frames per split;
- :mod:`pipeline.nyu.protocol`: pure numpy: the Kinect intrinsics, Ma's resize-and-crop protocol and the
  uniform sampling of sparse depth points (no I/O);
- :mod:`pipeline.nyu.check`: ``pipeline data check`` for both layouts.

The metrics (RMSE, REL, delta < 1.25) live with the other evaluators, in :mod:`pipeline.eval.indoor_depth`.
"""
