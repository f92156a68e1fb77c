"""DenseLiDAR downstream suite: depth completion, frustum detection and RGB-D SLAM on KITTI layouts."""

__version__ = "0.1.0"

# The public Python API (README, "Completing your own frames"), loaded on first use so that ``import pipeline``
# and the CLI's start import neither torch nor OpenCV.
_LAZY = {
    "Completer": "pipeline.completion.infer",
    "Completion": "pipeline.completion.infer",
    "load_completer": "pipeline.completion.backends",
    "project_scan": "pipeline.kitti.geometry",
    "Calib": "pipeline.kitti.calib",
    "read_object_calib": "pipeline.kitti.calib",
    "read_odometry_calib": "pipeline.kitti.calib",
    "read_image": "pipeline.kitti.files",
    "read_velodyne": "pipeline.kitti.files",
    "read_depth_png": "pipeline.kitti.files",
    "write_depth_png": "pipeline.kitti.files",
    "DataError": "pipeline.errors",
}
__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'pipeline' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
