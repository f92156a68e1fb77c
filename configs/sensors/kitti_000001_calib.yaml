# Sensor rig of the synthetic world (pipeline data synth).
#
# Calibration: the numbers of the real KITTI object calibration file
#   ../shared/kitti-samples/object/training/calib/000001.txt
# (KITTI 3D object benchmark, training frame 000001; 2011_09_26 rectification, 1242 x 375 images),
# copied here as numbers. KITTI data is CC BY-NC-SA 3.0 (Geiger et al., CVPR 2012 / IJRR 2013).
# P0..P3 project the rectified camera-0 frame to camera i; R0_rect rectifies camera 0; Tr_velo_to_cam maps
# Velodyne to the unrectified camera-0 frame (row-major 3x4).
calib:
  P0: [7.215377e+02, 0.0, 6.095593e+02, 0.0, 0.0, 7.215377e+02, 1.728540e+02, 0.0, 0.0, 0.0, 1.0, 0.0]
  P1: [7.215377e+02, 0.0, 6.095593e+02, -3.875744e+02, 0.0, 7.215377e+02, 1.728540e+02, 0.0, 0.0, 0.0, 1.0, 0.0]
  P2: [7.215377e+02, 0.0, 6.095593e+02, 4.485728e+01, 0.0, 7.215377e+02, 1.728540e+02, 2.163791e-01, 0.0, 0.0, 1.0, 2.745884e-03]
  P3: [7.215377e+02, 0.0, 6.095593e+02, -3.395242e+02, 0.0, 7.215377e+02, 1.728540e+02, 2.199936e+00, 0.0, 0.0, 1.0, 2.729905e-03]
  R0_rect: [9.999239e-01, 9.837760e-03, -7.445048e-03, -9.869795e-03, 9.999421e-01, -4.278459e-03, 7.402527e-03, 4.351614e-03, 9.999631e-01]
  Tr_velo_to_cam: [7.533745e-03, -9.999714e-01, -6.166020e-04, -4.069766e-03, 1.480249e-02, 7.280733e-04, -9.998902e-01, -7.631618e-02, 9.998621e-01, 7.523790e-03, 1.480755e-02, -2.717806e-01]
  Tr_imu_to_velo: [9.999976e-01, 7.553071e-04, -2.035826e-03, -8.086759e-01, -7.854027e-04, 9.998898e-01, -1.482298e-02, 3.195559e-01, 2.024406e-03, 1.482454e-02, 9.998881e-01, -7.997231e-01]
image_width: 1242
image_height: 375
# Height of the rectified camera-0 centre above the road (KITTI setup: 1.65 m; the Velodyne then sits at
# about 1.73 m, as Tr_velo_to_cam places it 7.6 cm above camera 0).
camera_height_m: 1.65
lidar:
  # Velodyne HDL-64E: 64 lasers in two blocks (upper 32 at about 1/3 deg spacing, lower 32 at about 1/2 deg),
  # +2.0 to -24.8 deg elevation in all (26.8 deg vertical field of view), 10 Hz rotation.
  upper_beams: 32
  upper_top_deg: 2.0
  upper_bottom_deg: -8.33
  lower_beams: 32
  lower_top_deg: -8.83
  lower_bottom_deg: -24.8
  # Firings per revolution and laser (0.176 deg). Chosen so that a scan of the synthetic street holds about
  # 120k points, as KITTI's scans (113k-127k points in the real object frames 000000-000005); the HDL-64E
  # fires about 2100 times a turn at 10 Hz.
  azimuth_steps: 2050
  max_range_m: 120.0
  min_range_m: 2.0
  range_noise_m: 0.02        # 1 sigma, the HDL-64E specification (< 2 cm)
  dropout: 0.02              # chance that any return is lost, on top of material-dependent losses
  reflectance_noise: 0.03
