"""The ground floor: everything that touches KITTI files (readers, writers, calibration, geometry, layouts)."""
