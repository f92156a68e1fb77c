"""DenseLiDAR's pure core: pseudo depth, rectification, the DCU model, losses and post-processing.

The array API takes and returns float32 (H, W) depth maps in metres, 0 meaning no value::

    from pipeline.completion import pseudo_depth, rectify, postprocess
    pseudo = pseudo_depth(sparse)                 # IP-Basic fill (paper configuration)
    sparse_r = rectify(sparse, pseudo)            # drop penetrating points (|sparse - pseudo| > 1 m)
    dense_pp = postprocess(pred, pseudo)          # drop predicted outliers (the paper's dynamic rule)

The torch parts (``model``, ``losses``) are imported from their modules so that the array API does not
load torch.
"""

from pipeline.completion.postprocess import DYNAMIC, dynamic_threshold, keep_mask, postprocess
from pipeline.completion.pseudo_depth import PAPER_FILL, FillConfig, IPBasicFill, pseudo_depth, pseudo_gt
from pipeline.completion.rectify import DEFAULT_RECTIFY_THRESHOLD_M, gt_plus, penetration_mask, rectify

__all__ = [
    "DEFAULT_RECTIFY_THRESHOLD_M", "DYNAMIC", "PAPER_FILL", "FillConfig", "IPBasicFill", "dynamic_threshold",
    "gt_plus", "keep_mask", "penetration_mask", "postprocess", "pseudo_depth", "pseudo_gt", "rectify",
]
