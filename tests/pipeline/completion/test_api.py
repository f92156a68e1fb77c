"""The Python API: ``Completer.from_weights(path).complete(rgb, sparse, K)``, ``project_scan``, lazy ``pipeline``
names, and the README's example run as written."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pipeline
from pipeline.completion.infer import Completer, Completion
from pipeline.completion.model import DCU
from pipeline.kitti.calib import read_object_calib
from pipeline.kitti.files import read_image, read_velodyne
from pipeline.kitti.geometry import project_scan, sparse_depth_from_scan
from pipeline.torchutil import save_checkpoint

REPO = Path(__file__).resolve().parents[3]
K_KITTI = np.array([[721.5377, 0.0, 609.5593], [0.0, 721.5377, 172.854], [0.0, 0.0, 1.0]])


@pytest.fixture
def tiny_weights(tmp_path):
    m = DCU(width=0.05)  # residual head starts at zero: prediction == pseudo depth (clipped to the 2 m floor)
    p = tmp_path / "tiny.pt"
    save_checkpoint(p, m, {**m.hparams, "rectification": True, "rectify_threshold_m": 1.0})
    return p


def frame(h=48, w=80):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    sparse = np.where(rng.uniform(size=(h, w)) < 0.1, rng.uniform(3, 40, (h, w)), 0).astype(np.float32)
    return rgb, sparse


def test_complete_returns_the_completion_with_K(tiny_weights, one_torch_thread):
    rgb, sparse = frame()
    comp = Completer.from_weights(tiny_weights, device="cpu")
    res = comp.complete(rgb, sparse, K_KITTI)
    assert isinstance(res, Completion)
    assert res.dense.shape == res.dense_pp.shape == (48, 80) and res.dense.dtype == np.float32
    np.testing.assert_allclose(res.dense, np.clip(res.inputs.pseudo, 2.0, 255.0), atol=1e-4)
    np.testing.assert_array_equal(res.K, K_KITTI)
    # K does not change the depth: the unit is intrinsics-free
    other = comp.complete(rgb, sparse, np.array([[100.0, 0, 40], [0, 90.0, 24], [0, 0, 1]]))
    np.testing.assert_array_equal(other.dense, res.dense)
    assert comp(rgb, sparse).K is None


def test_points_cam_reproject_onto_their_pixels(tiny_weights, one_torch_thread):
    rgb, sparse = frame()
    res = Completer.from_weights(tiny_weights, device="cpu").complete(rgb, sparse, K_KITTI)
    pts = res.points_cam("dense")
    v, u = np.nonzero(res.dense > 0)
    assert pts.shape == (v.size, 3)
    np.testing.assert_allclose(pts[:, 2], res.dense[v, u], rtol=1e-6)  # z is the depth
    uvw = pts @ K_KITTI.T
    np.testing.assert_allclose(uvw[:, 0] / uvw[:, 2], u, atol=1e-6)
    np.testing.assert_allclose(uvw[:, 1] / uvw[:, 2], v, atol=1e-6)
    # by hand for one pixel: x = (u - cx) z / fx
    i = 7
    assert pts[i, 0] == pytest.approx((u[i] - 609.5593) * res.dense[v[i], u[i]] / 721.5377)
    with pytest.raises(ValueError, match="no intrinsics"):
        Completer.from_weights(tiny_weights, device="cpu")(rgb, sparse).points_cam()


@pytest.mark.parametrize("change, error, message", [
    (lambda r, s, k: (r.astype(np.float32), s, k), TypeError, "rgb must be uint8, got float32"),
    (lambda r, s, k: (r[..., 0], s, k), ValueError, r"rgb must have shape \(H, W, 3\), got \(48, 80\)"),
    (lambda r, s, k: (r, (s * 256).astype(np.uint16), k), TypeError, "float32 metres, got uint16.*read_depth_png"),
    (lambda r, s, k: (r, s[None], k), ValueError, r"sparse must have shape \(H, W\), got \(1, 48, 80\)"),
    (lambda r, s, k: (r, s[:, :64], k), ValueError, r"image's shape \(H, W\) = \(48, 80\), got \(48, 64\)"),
    (lambda r, s, k: (r, np.where(s > 0, np.nan, 0).astype(np.float32), k), ValueError, "non-finite"),
    (lambda r, s, k: (r, -s, k), ValueError, "negative"),
    (lambda r, s, k: (r, s, np.eye(3, 4)), ValueError, r"K must have shape \(3, 3\), got \(3, 4\)"),
    (lambda r, s, k: (r, s, np.diag([0.0, 1.0, 1.0])), ValueError, "fx, fy > 0"),
    (lambda r, s, k: (r, s, k.tolist()), TypeError, "K must be a numpy array, got list"),
])
def test_complete_checks_its_inputs(tiny_weights, change, error, message):
    rgb, sparse = frame()
    comp = Completer.from_weights(tiny_weights, device="cpu")
    with pytest.raises(error, match=message):
        comp.complete(*change(rgb, sparse, K_KITTI))


def test_project_scan_is_the_projects_projection(kitti_samples):
    t = kitti_samples / "object" / "training"
    scan, calib = read_velodyne(t / "velodyne" / "000001.bin"), read_object_calib(t / "calib" / "000001.txt")
    got = project_scan(scan, calib, (375, 1242))
    assert got.dtype == np.float32 and got.shape == (375, 1242)
    np.testing.assert_array_equal(got, sparse_depth_from_scan(scan, calib, (375, 1242), cam=2))
    assert 15000 < (got > 0).sum() < 25000 and 2.0 < got[got > 0].min() and got.max() < 90.0
    # another camera sees the scan at other pixels
    assert not np.array_equal(project_scan(scan, calib, (375, 1242), cam=3) > 0, got > 0)
    with pytest.raises(ValueError, match=r"scan must be \(N, >=3\)"):
        project_scan(scan[:, :2], calib, (375, 1242))
    with pytest.raises(ValueError, match="shape must be"):
        project_scan(scan, calib, (375.0, 1242))
    with pytest.raises(ValueError, match="non-finite"):
        project_scan(np.full((3, 4), np.nan, np.float32), calib, (375, 1242))


def test_import_pipeline_imports_no_torch_and_lists_its_api():
    code = ("import sys, pipeline; assert 'torch' not in sys.modules and 'cv2' not in sys.modules; "
            "print(sorted(pipeline.__all__))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    for name in pipeline.__all__:
        assert getattr(pipeline, name) is not None
    assert pipeline.Completer is Completer and pipeline.project_scan is project_scan
    with pytest.raises(AttributeError, match="no attribute 'Complete'"):
        pipeline.Complete  # noqa: B018


def readme_example() -> str:
    text = (REPO / "README.md").read_text()
    section = text.split("## Completing your own frames", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "the section holds one Python example"
    return blocks[0]


def test_readme_example_runs(kitti_samples, monkeypatch, capsys, one_torch_thread):
    """The README's example, as written, on the real sample frame with the shipped weights."""
    monkeypatch.setenv("KITTI_OBJECT", str(kitti_samples / "object"))
    monkeypatch.chdir(REPO)  # the example names the shipped weights relative to the checkout
    ns: dict = {}
    exec(compile(readme_example(), "README.md", "exec"), ns)
    res, rgb = ns["result"], ns["rgb"]
    assert res.dense.shape == rgb.shape[:2] == (375, 1242)
    assert (res.dense[125:] > 0).mean() > 0.99
    np.testing.assert_array_equal(res.K, read_object_calib(
        kitti_samples / "object" / "training" / "calib" / "000001.txt").P[2][:, :3])
    assert ns["points"].shape == ((res.dense_pp > 0).sum(), 3)
    assert "completed" in capsys.readouterr().out


def test_readme_example_uses_the_public_names_only():
    code = readme_example()
    assert "from pipeline import" in code and "pipeline." not in code.replace("from pipeline import", "")
    assert "Completer.from_weights(" in code and ".complete(rgb, sparse, K)" in code and "project_scan(" in code
    assert read_image is pipeline.read_image
