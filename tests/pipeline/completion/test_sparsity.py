"""Range-view line subsampling: a scan with known beams keeps exactly every k-th beam."""

from __future__ import annotations

import numpy as np

from pipeline.completion.sparsity import HDL64E_ELEVATIONS_DEG, beam_ids, elevation_deg, subsample_lines
from pipeline.kitti import calib, files, geometry


def test_nominal_table():
    assert HDL64E_ELEVATIONS_DEG.shape == (64,)
    assert HDL64E_ELEVATIONS_DEG[0] == 2.0 and np.isclose(HDL64E_ELEVATIONS_DEG[31], 2.0 - 31 / 3)
    assert np.isclose(HDL64E_ELEVATIONS_DEG[-1], -8.0 - 5 / 6 - 15.5)
    assert np.all(np.diff(HDL64E_ELEVATIONS_DEG) < 0)
    np.testing.assert_array_equal(beam_ids(HDL64E_ELEVATIONS_DEG + 0.1), np.arange(64))
    np.testing.assert_array_equal(beam_ids(np.array([10.0, -40.0])), [0, 63])


def test_keeps_every_kth_beam(kitti_samples):
    c = calib.read_object_calib(kitti_samples / "object" / "training" / "calib" / "000001.txt")
    # a synthetic scan on the nominal beams: a wall 20 m ahead, 400 azimuths per beam
    az = np.radians(np.linspace(-35, 35, 400))
    el = np.radians(HDL64E_ELEVATIONS_DEG)
    A, E = np.meshgrid(az, el)
    r = 20.0 / (np.cos(E) * np.cos(A))
    pts = np.stack([r * np.cos(E) * np.cos(A), r * np.cos(E) * np.sin(A), r * np.sin(E)], -1).reshape(-1, 3)
    beam = np.repeat(np.arange(64), 400)
    assert np.array_equal(beam_ids(elevation_deg(pts)), beam)
    scan = np.hstack([pts, np.zeros((len(pts), 1))]).astype(np.float32)
    d = geometry.sparse_depth_from_scan(scan, c, (375, 1242))
    d = files.depth_to_uint16(d).astype(np.float32) / 256  # as read from a PNG
    vu, _, idx = geometry.project_velo(scan, c, (375, 1242))
    for k in (2, 4):
        sub = subsample_lines(d, c, k)
        kept_beams = set(np.unique(beam[idx][sub[vu[:, 0], vu[:, 1]] > 0]))
        assert kept_beams and all(b % k == 0 for b in kept_beams)
        want = np.zeros_like(d, bool)
        want[vu[beam[idx] % k == 0, 0], vu[beam[idx] % k == 0, 1]] = True
        # pixels hit by a kept beam stay (unless a dropped beam's point won the pixel), others go
        assert ((sub > 0) & ~want).sum() == 0
        assert (sub > 0).sum() >= 0.9 * (want & (d > 0)).sum()
    np.testing.assert_array_equal(subsample_lines(d, c, 1), d)
