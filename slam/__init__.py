"""ORB-SLAM RGB-D / stereo / monocular runs on KITTI odometry sequences."""
