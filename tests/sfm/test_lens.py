"""A wide phone lens: the structure-from-motion estimates its barrel distortion with the poses,
and the capture's cameras are the undistorted pinhole."""

import json

import numpy as np
import pytest

from helpers.photo_bed import render_photo_bed
from structuregs.capture.io import read_capture
from structuregs.sfm.config import SfmConfig
from structuregs.sfm.frame import similarity
from structuregs.sfm.reconstruct import run_colmap


@pytest.mark.slow
@pytest.mark.parametrize("effects", ["lens", "lens=1.6"])
def test_a_barrel_lens_is_estimated_with_the_poses(tmp_path, effects):
    """12 + 12 photos through a lens of k1 -0.06 (level 1, seed 0) or -0.095 (level 1.6): all
    registered, k1 within 0.01 of the truth, camera centres within 1 % of the walk's size."""
    truth = render_photo_bed("builtin:drawer", tmp_path / "truth", views=12, effects=effects)
    k1 = json.loads((truth / "capture.json").read_text())["scene"]["lens"]["k1"]
    photos = truth / "photos"
    names = sorted(f"{s}/{p.name}" for s in ("start", "end") for p in (photos / s).iterdir())
    (tmp_path / "sfm").mkdir()
    cfg = SfmConfig(progress=False, camera_model="SIMPLE_RADIAL")
    rec = run_colmap(photos, names, tmp_path / "sfm", cfg, None, {}, lambda _: None)
    assert sorted(rec.cams) == names  # every photo registered
    K, dist, _ = next(iter(rec.cams.values()))
    print(f"k1 true {k1:.4f} estimated {dist[0]:.4f}, f {K[0, 0]:.1f}")
    assert abs(dist[0] - k1) < 0.01
    cap = read_capture(truth)
    true = {f"{st.name}/{v.name}.jpg": v.camera for st in cap.states for v in st.views}
    assert abs(K[0, 0] / true[names[0]].K[0, 0] - 1) < 0.02
    got = np.stack([-V[:3, :3].T @ V[:3, 3] for _, _, V in (rec.cams[n] for n in names)])
    want = np.stack([true[n].center for n in names])
    s, R, t = similarity(got, want)
    err = np.linalg.norm((s * got @ R.T + t) - want, axis=1)
    size = np.linalg.norm(want - want.mean(0), axis=1).mean()
    assert np.median(err) < 0.01 * size and err.max() < 0.03 * size, (err.max(), size)


def test_an_unsupported_camera_model_is_refused_before_any_work(tmp_path):
    from PIL import Image

    from structuregs.errors import CaptureError

    (tmp_path / "start").mkdir()
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(tmp_path / "start" / "a.jpg")
    cfg = SfmConfig(progress=False, camera_model="FISHEYE")
    with pytest.raises(CaptureError, match="sfm.camera_model 'FISHEYE' is not supported"):
        run_colmap(tmp_path, ["start/a.jpg"], tmp_path, cfg, None, {}, lambda _: None)
    assert not (tmp_path / "database.db").exists()
