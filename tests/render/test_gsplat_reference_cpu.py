"""CPU checks against gsplat 1.5.3 itself: its pure-torch reference functions and its signature.

gsplat's CUDA code cannot run here; these pin down what can be compared without it: the
projection against ``gsplat.cuda._torch_impl._fully_fused_projection`` (gsplat's own reference,
3.33-sigma radii, no opacity-aware bound), the SH against ``_spherical_harmonics``, covariances
against ``_quat_scale_to_covar_preci``, and the gsplat backend's call against the real signature
of ``gsplat.rasterization``. Tolerances: gsplat's test_basic.py (rtol = atol = 1e-4, radii +-1).
"""

from __future__ import annotations

import inspect

import pytest
import torch
from render_scenes import random_scene

from structuregs.render import quat_scale_to_covar
from structuregs.render.geometry import project_gaussians
from structuregs.render.gsplat_backend import gsplat_call
from structuregs.render.sh import spherical_harmonics

torch_impl = pytest.importorskip("gsplat.cuda._torch_impl")
TOL = {"rtol": 1e-4, "atol": 1e-4}


def test_projection_matches_gsplat_torch_reference():
    sc = random_scene(500, n_cam=3, width=96, height=64, seed=12, log_scale=(-4.5, -2.0))
    cov = quat_scale_to_covar(sc["quats"], sc["scales"])
    gs_cov, _ = torch_impl._quat_scale_to_covar_preci(sc["quats"], sc["scales"])
    torch.testing.assert_close(cov, gs_cov, rtol=1e-5, atol=1e-7)
    radii, means2d, depths, conics, _ = torch_impl._fully_fused_projection(
        sc["means"], gs_cov, sc["viewmats"], sc["Ks"], 96, 64
    )
    p = project_gaussians(sc["means"], cov, sc["viewmats"], sc["Ks"], 96, 64)  # no opacities
    valid = (radii > 0).all(-1)
    assert valid.sum() > 1000 and p.radii.dtype == radii.dtype == torch.int32
    torch.testing.assert_close(p.radii, radii, rtol=0, atol=1)
    torch.testing.assert_close(p.means2d[valid], means2d[valid], **TOL)
    torch.testing.assert_close(p.depths[valid], depths[valid], **TOL)
    torch.testing.assert_close(p.conics[valid], conics[valid], **TOL)


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_spherical_harmonics_match_gsplat_torch_reference(degree):
    g = torch.Generator().manual_seed(degree)
    dirs = torch.randn(200, 3, generator=g)
    coeffs = torch.randn(200, 16, 3, generator=g)
    ours = spherical_harmonics(degree, dirs, coeffs)
    theirs = torch_impl._spherical_harmonics(degree, dirs, coeffs)
    torch.testing.assert_close(ours, theirs, rtol=1e-5, atol=1e-5)
    assert (
        ours - spherical_harmonics(max(degree - 1, 0), dirs, coeffs)
    ).abs().max() > 0 or degree == 0


def test_gsplat_backend_call_fits_gsplat_rasterization_signature():
    gsplat = pytest.importorskip("gsplat")
    sc = random_scene(5)
    cov = quat_scale_to_covar(sc["quats"], sc["scales"])
    args, kwargs = gsplat_call(
        sc["means"], sc["quats"], sc["scales"], sc["opacities"], sc["colors"], sc["viewmats"],
        sc["Ks"], 16, 16, near_plane=0.01, far_plane=1e10, eps2d=0.3, radius_clip=0.0,
        sh_degree=None, backgrounds=None, render_mode="RGB+ED", covars=cov, absgrad=False,
        tile_size=16, rasterize_mode="classic",
    )  # fmt: skip
    bound = inspect.signature(gsplat.rasterization).bind(*args, **kwargs)  # raises on a bad name
    assert bound.arguments["packed"] is False
    assert bound.arguments["covars"] is cov
    assert bound.arguments["quats"] is None and bound.arguments["scales"] is None
    assert bound.arguments["width"] == 16 and bound.arguments["render_mode"] == "RGB+ED"


def test_covariance_triangle_and_camera_centres_match_gsplat_rasterization_forms():
    """The gsplat backend's two host-wait-free forms: the upper triangle gsplat.rasterization
    takes with list indexing, and the camera centres it gets from torch.inverse."""
    from structuregs.render.gsplat_backend import camera_centres, covariance_triu

    sc = random_scene(50, n_cam=4, seed=5)
    cov = quat_scale_to_covar(sc["quats"], sc["scales"]).reshape(2, 25, 3, 3)
    tri = ([0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2])
    assert torch.equal(covariance_triu(cov), cov[..., tri[0], tri[1]])
    vm = sc["viewmats"].reshape(2, 2, 4, 4)
    torch.testing.assert_close(
        camera_centres(vm), torch.inverse(vm)[..., :3, 3], rtol=1e-5, atol=1e-5
    )
