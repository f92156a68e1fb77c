"""DenseLiDAR downstream suite: depth completion, frustum detection and RGB-D SLAM on KITTI layouts."""

__version__ = "0.1.0"
