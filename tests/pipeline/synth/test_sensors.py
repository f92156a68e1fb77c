"""Cameras and LiDAR placed by the KITTI calibration."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.kitti.geometry import rect_to_image, transform_points
from pipeline.synth import meshes as M
from pipeline.synth.presets import load_sensors
from pipeline.synth.raycast import Caster
from pipeline.synth.sensors import Rig, box_pixels, scan_lidar
from pipeline.synth.textures import texture_bank
from pipeline.synth.trajectory import planar_poses

RIG = Rig(load_sensors())


def test_pixel_rays_project_back_onto_their_pixel():
    rng = np.random.default_rng(0)
    for cam in (2, 3):
        idx = rng.integers(0, RIG.H * RIG.W, 200)
        depth = rng.uniform(1, 80, 200)
        X = RIG.camera_center_rect(cam) + RIG.pixel_dirs(cam)[idx] * depth[:, None]
        uv, z = rect_to_image(X, RIG.calib.P[cam])
        v, u = np.divmod(idx, RIG.W)
        np.testing.assert_allclose(uv, np.stack([u, v], 1), atol=1e-3)
        np.testing.assert_allclose(z, depth, rtol=1e-5)  # the ray parameter is the depth KITTI stores


def test_box_pixels_cover_every_pixel_that_sees_the_box():
    T = planar_poses(np.zeros((1, 2)), np.zeros(1), 1.65)[0]
    for x0, y0 in ((6.0, -1.0), (1.0, -3.0), (-1.0, 1.5)):  # ahead, beside (partly behind the camera), close left
        V, F = M.box(x0, y0, 0.0, x0 + 4.0, y0 + 1.8, 1.5, bottom=True)
        c = Caster(M.part(V, F, M.Material.CAR_PAINT))
        o, d = RIG.camera_rays(2, T)
        hit = np.flatnonzero(c.cast(o, d).hit)
        pix = box_pixels(V[None], T, RIG.calib.P[2], RIG.image_shape)
        assert set(hit.tolist()) <= set(pix.tolist())
        if len(hit):
            assert len(pix) < 2.0 * len(hit) + 4 * RIG.W


@pytest.mark.slow
def test_lidar_on_an_empty_road_sees_the_ground_at_its_mounting_height():
    ground = M.part(np.array([[-500, -500, 0], [500, -500, 0], [500, 500, 0], [-500, 500, 0.0]]),
                    np.array([[0, 1, 2], [0, 2, 3]]), M.Material.ASPHALT)
    T = planar_poses(np.zeros((1, 2)), np.zeros(1), 1.65)[0]
    Tv = RIG.T_world_velo(T)
    h_velo = Tv[2, 3]
    assert abs(h_velo - 1.726) < 0.005  # 7.6 cm above camera 0, as Tr_velo_to_cam says
    scan = scan_lidar(Caster(ground), RIG, Tv, texture_bank(0), np.random.default_rng(0))
    world = transform_points(Tv, scan)
    assert np.abs(world[:, 2]).max() < 0.15  # on the road, within range noise
    lid = RIG.cfg.lidar
    el = np.radians(lid.elevations_deg())
    reach = h_velo / np.sin(-np.minimum(el, -1e-9)) <= lid.max_range_m
    expect = reach.sum() * lid.azimuth_steps * (1 - lid.dropout)
    assert abs(len(scan) - expect) < 0.05 * expect
    r = scan[:, 3]
    assert r.min() >= 0 and r.max() <= 0.99
    np.testing.assert_allclose(r * 100, np.round(r * 100), atol=1e-3)  # 0.01 steps, like KITTI


def test_limiting_agent_rays_to_their_boxes_and_shadow_volumes_changes_nothing():
    from types import SimpleNamespace

    from pipeline.synth.sensors import render_camera

    ground = M.part(np.array([[-200, -200, 0], [200, -200, 0], [200, 200, 0], [-200, 200, 0.0]]),
                    np.array([[0, 1, 2], [0, 2, 3]]), M.Material.ASPHALT)
    boxes, agents = [], []
    for x0, y0 in ((8.0, -3.0), (15.0, 2.0), (1.0, -3.5), (30.0, -6.0)):  # one beside the camera
        V, F = M.box(x0, y0, 0.0, x0 + 4.0, y0 + 1.8, 1.5)
        boxes.append(V)
        agents.append(M.part(V, F, M.Material.CAR_PAINT, (0.6, 0.1, 0.1), instance=1_000_000 + len(agents)))
    c = Caster(ground)
    c.set_dynamic(M.concat(agents))
    world = SimpleNamespace(sun=np.array([-0.5, 0.3, 0.6]) / np.linalg.norm([-0.5, 0.3, 0.6]))  # low, behind
    T = planar_poses(np.zeros((1, 2)), np.zeros(1), 1.65)[0]
    a, _ = render_camera(c, RIG, 2, T, world, texture_bank(0), np.random.default_rng(0))
    b, _ = render_camera(c, RIG, 2, T, world, texture_bank(0), np.random.default_rng(0), agent_corners=np.array(boxes))
    np.testing.assert_array_equal(a.instance, b.instance)
    np.testing.assert_array_equal(a.depth_m, b.depth_m)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    assert (a.instance >= 1_000_000).sum() > 1000


@pytest.mark.slow
def test_camera_3_reusing_camera_2_shading_matches_its_own_render():
    from pipeline.synth.presets import get_preset
    from pipeline.synth.render import FrameRenderer, drive_setup, frame_rng
    from pipeline.synth.sensors import render_camera

    setup = drive_setup(0, 1, get_preset("tiny"), 1.65)
    fr = FrameRenderer(setup, RIG, texture_bank(0), np.arange(len(setup.poses)))
    k = 4
    fr.camera(k, 2)
    reused = fr.camera(k, 3)
    own, _ = render_camera(fr.caster, RIG, 3, setup.poses[k], setup.world, texture_bank(0),
                           frame_rng(setup.seed_words, k, 2), agent_corners=fr.agent_corners)
    np.testing.assert_array_equal(reused.depth_m, own.depth_m)  # geometry is cast, never reused
    np.testing.assert_array_equal(reused.instance, own.instance)
    diff = np.abs(reused.rgb.astype(int) - own.rgb.astype(int))
    assert diff.mean() < 1.5 and np.percentile(diff, 99) < 25  # resampling, noise aside: the same picture
