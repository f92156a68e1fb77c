"""F-PointNet 3D detection on frustum point sets (sparse, dense, post-processed dense)."""
