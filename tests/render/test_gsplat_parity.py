"""torch backend vs gsplat 1.5.3 on CUDA: same inputs, same images, alphas, depths and gradients.

Tolerances are gsplat's own (its tests/test_basic.py): projection outputs rtol = atol = 1e-4,
radii within 1 pixel; rasterize_to_pixels gradients: means2d 5e-3, conics 1e-3, colors 1e-3,
opacities 2e-3, backgrounds 1e-3. gsplat's CUDA code is compiled with -use_fast_math and
multiplies transmittances in float32 while ours sums log(1 - alpha) in float64, so a pixel whose
alpha sits within float error of the 1/255 or T = 1e-4 cut-offs can flip; such flips are counted
(`_close`) and must stay below MAX_FLIP_RATIO of the elements.
"""

from __future__ import annotations

import pytest
import torch
from render_scenes import random_scene

from structuregs.render import quat_scale_to_covar, rasterization

pytestmark = pytest.mark.gpu

PROJ_TOL = {"rtol": 1e-4, "atol": 1e-4}
IMG_TOL = {"rtol": 1e-4, "atol": 1e-4}
GRAD_TOL = {
    "means2d": {"rtol": 5e-3, "atol": 5e-3},
    "conics": {"rtol": 1e-3, "atol": 1e-3},
    "colors": {"rtol": 1e-3, "atol": 1e-3},
    "opacities": {"rtol": 2e-3, "atol": 2e-3},
    "backgrounds": {"rtol": 1e-3, "atol": 1e-3},
}
MAX_FLIP_RATIO = 1e-3


def _close(
    name: str,
    got: torch.Tensor,
    want: torch.Tensor,
    rtol: float,
    atol: float,
    max_ratio: float = MAX_FLIP_RATIO,
):
    """assert_close, but a tiny fraction of threshold flips is allowed (reported in the message)."""
    got, want = got.detach().double(), want.detach().double()
    bad = (got - want).abs() > atol + rtol * want.abs()
    ratio = bad.float().mean().item()
    err = (got - want).abs().max().item()
    print(
        f"{name}: max abs err {err:.3e}, mismatched {bad.sum().item()} / {bad.numel()} ({ratio:.2e})"
    )
    assert ratio <= max_ratio, (
        f"{name}: {ratio:.2e} of elements outside rtol={rtol}, atol={atol} (max err {err:.3e})"
    )


@pytest.fixture(scope="module")
def gs():
    gsplat = pytest.importorskip("gsplat")
    from structuregs.render import gsplat_available

    if not gsplat_available():
        pytest.skip("gsplat's CUDA extension is not usable here")
    return gsplat


def _scene(n=2000, n_cam=3, size=(96, 64), seed=0):
    sc = random_scene(
        n, n_cam=n_cam, width=size[0], height=size[1], seed=seed, log_scale=(-4.5, -2.5)
    )
    return {k: (v.cuda() if isinstance(v, torch.Tensor) else v) for k, v in sc.items()}


def test_auto_backend_is_gsplat_on_cuda(gs, monkeypatch):
    sc = _scene(n=50, n_cam=1)
    monkeypatch.delenv("STRUCTUREGS_BACKEND", raising=False)
    args = [sc[k] for k in ("means", "quats", "scales", "opacities", "colors", "viewmats", "Ks")]
    _, _, meta = rasterization(*args, sc["width"], sc["height"])
    assert meta["backend"] == "gsplat"
    monkeypatch.setenv("STRUCTUREGS_BACKEND", "torch")
    _, _, meta = rasterization(*args, sc["width"], sc["height"])
    assert meta["backend"] == "torch"


def test_projection_matches_gsplat(gs):
    from gsplat.cuda._wrapper import fully_fused_projection

    from structuregs.render.geometry import project_gaussians

    sc = _scene()
    cov = quat_scale_to_covar(sc["quats"], sc["scales"])
    w, h = sc["width"], sc["height"]
    triu = cov[:, [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
    radii, means2d, depths, conics, _ = fully_fused_projection(
        sc["means"],
        triu,
        None,
        None,
        sc["viewmats"],
        sc["Ks"],
        w,
        h,
        packed=False,
        opacities=sc["opacities"],
    )
    p = project_gaussians(
        sc["means"], cov, sc["viewmats"], sc["Ks"], w, h, opacities=sc["opacities"]
    )
    assert p.radii.dtype == radii.dtype == torch.int32 and p.radii.shape == radii.shape
    valid = (radii > 0).all(-1) & (p.radii > 0).all(-1)
    assert valid.sum() > 1000
    torch.testing.assert_close(p.radii, radii, rtol=0, atol=1)
    torch.testing.assert_close(p.means2d[valid], means2d[valid], **PROJ_TOL)
    torch.testing.assert_close(p.depths[valid], depths[valid], **PROJ_TOL)
    torch.testing.assert_close(p.conics[valid], conics[valid], **PROJ_TOL)


def test_rasterize_to_pixels_matches_gsplat(gs):
    from gsplat.cuda._wrapper import fully_fused_projection, isect_offset_encode, isect_tiles
    from gsplat.cuda._wrapper import rasterize_to_pixels as gs_rasterize

    from structuregs.render.torch_backend import rasterize_to_pixels

    sc = _scene()
    n_cam, n = sc["viewmats"].shape[0], sc["means"].shape[0]
    w, h, tile = sc["width"], sc["height"], 16
    cov = quat_scale_to_covar(sc["quats"], sc["scales"])[:, [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
    radii, means2d, depths, conics, _ = fully_fused_projection(
        sc["means"],
        cov,
        None,
        None,
        sc["viewmats"],
        sc["Ks"],
        w,
        h,
        packed=False,
        opacities=sc["opacities"],
    )
    valid = (radii > 0).all(-1)
    # gsplat leaves culled entries undefined; give both backends the same finite values
    means2d = torch.where(valid[..., None], means2d, 0.0).detach().requires_grad_()
    conics = torch.where(valid[..., None], conics, 0.0).detach().requires_grad_()
    depths = torch.where(valid, depths, 0.0)
    colors = torch.rand(n_cam, n, 4, device="cuda").requires_grad_()  # RGB + a depth-like channel
    opacities = sc["opacities"][None].expand(n_cam, n).contiguous().requires_grad_()
    bgs = torch.rand(n_cam, 4, device="cuda").requires_grad_()
    tw, th = (w + tile - 1) // tile, (h + tile - 1) // tile
    _, isect_ids, flatten_ids = isect_tiles(
        means2d, radii, depths, tile, tw, th, packed=False, n_images=n_cam
    )
    offsets = isect_offset_encode(isect_ids, n_cam, tw, th)
    want = gs_rasterize(
        means2d, conics, colors, opacities, w, h, tile, offsets, flatten_ids, backgrounds=bgs
    )
    got = rasterize_to_pixels(
        means2d, conics, colors, opacities, radii, depths, w, h, backgrounds=bgs
    )
    _close("render_colors", got[0], want[0], **IMG_TOL)
    _close("render_alphas", got[1], want[1], **IMG_TOL)
    v_c, v_a = torch.randn_like(want[0]), torch.randn_like(want[1])
    inputs = (means2d, conics, colors, opacities, bgs)
    g_want = torch.autograd.grad((want[0] * v_c).sum() + (want[1] * v_a).sum(), inputs)
    g_got = torch.autograd.grad((got[0] * v_c).sum() + (got[1] * v_a).sum(), inputs)
    for name, a, b in zip(
        ["means2d", "conics", "colors", "opacities", "backgrounds"], g_got, g_want
    ):
        _close(f"v_{name}", a, b, **GRAD_TOL[name])


@pytest.mark.parametrize("sh_degree", [None, 3])
def test_rasterization_end_to_end_matches_gsplat(gs, sh_degree):
    sc = _scene(seed=1)
    n = sc["means"].shape[0]
    covars = quat_scale_to_covar(sc["quats"], sc["scales"])
    # an anisotropic box scale S, as the part model uses: Sigma' = S Sigma S
    s = torch.diag(torch.tensor([1.5, 0.7, 1.0], device="cuda"))
    covars = s @ covars @ s
    g = torch.Generator(device="cuda").manual_seed(0)
    colors = (
        torch.rand(n, 16, 3, device="cuda", generator=g) * 0.4
        if sh_degree is not None
        else sc["colors"]
    )
    bgs = torch.rand(sc["viewmats"].shape[0], 3, device="cuda", generator=g)
    outs, grads, metas = {}, {}, {}
    for backend in ("torch", "gsplat"):
        leaves = {
            "means": sc["means"].clone().requires_grad_(),
            "covars": covars.clone().requires_grad_(),
            "opacities": sc["opacities"].clone().requires_grad_(),
            "colors": colors.clone().requires_grad_(),
        }
        c, a, meta = rasterization(
            leaves["means"],
            None,
            None,
            leaves["opacities"],
            leaves["colors"],
            sc["viewmats"],
            sc["Ks"],
            sc["width"],
            sc["height"],
            covars=leaves["covars"],
            sh_degree=sh_degree,
            backgrounds=bgs,
            render_mode="RGB+ED",
            backend=backend,
        )
        assert meta["backend"] == backend
        meta["means2d"].retain_grad()
        w_c = torch.randn(
            c.shape, device="cuda", generator=torch.Generator(device="cuda").manual_seed(1)
        )
        ((c * w_c).sum() + a.sum()).backward()
        outs[backend], metas[backend] = (c, a), meta
        grads[backend] = {k: v.grad for k, v in leaves.items()} | {"means2d": meta["means2d"].grad}
    (c_t, a_t), (c_g, a_g) = outs["torch"], outs["gsplat"]
    assert metas["torch"]["radii"].shape == metas["gsplat"]["radii"].shape
    assert metas["torch"]["radii"].dtype == metas["gsplat"]["radii"].dtype
    _close("rgb", c_t[..., :3], c_g[..., :3], rtol=1e-3, atol=1e-3)
    _close("alpha", a_t, a_g, rtol=1e-3, atol=1e-3)
    covered = a_g[..., 0] > 0.05
    _close("expected depth", c_t[..., 3][covered], c_g[..., 3][covered], rtol=1e-3, atol=1e-3)
    valid = (metas["gsplat"]["radii"] > 0).all(-1)
    _close(
        "v_means2d",
        grads["torch"]["means2d"][valid],
        grads["gsplat"]["means2d"][valid],
        **GRAD_TOL["means2d"],
    )
    for k in ("means", "covars", "opacities", "colors"):
        ref = grads["gsplat"][k]
        scale = ref.abs().max().item()
        # 3D gradients chain many float32 terms; compare relative to the largest entry
        _close(f"v_{k}", grads["torch"][k] / scale, ref / scale, rtol=1e-2, atol=1e-3)


def test_batched_scenes_match_on_gsplat(gs):
    """means [B, N, 3]: gsplat's one batched launch equals its B separate calls, and the torch
    backend's batched path (one call per scene)."""
    scenes = [_scene(n=1500, n_cam=2, seed=s) for s in (2, 3)]
    covs = [quat_scale_to_covar(s["quats"], s["scales"]) for s in scenes]
    stack = lambda k: torch.stack([s[k] for s in scenes])  # noqa: E731
    out = {}
    for backend in ("gsplat", "torch"):
        c, a, meta = rasterization(
            stack("means"),
            None,
            None,
            stack("opacities"),
            stack("colors"),
            stack("viewmats"),
            stack("Ks"),
            scenes[0]["width"],
            scenes[0]["height"],
            covars=torch.stack(covs),
            render_mode="RGB+ED",
            backend=backend,
        )
        assert c.shape[:2] == (2, 2) and meta["means2d"].shape == (2, 2, 1500, 2)
        out[backend] = (c, a)
    for i, s in enumerate(scenes):
        c1, a1, _ = rasterization(
            s["means"],
            None,
            None,
            s["opacities"],
            s["colors"],
            s["viewmats"],
            s["Ks"],
            s["width"],
            s["height"],
            covars=covs[i],
            render_mode="RGB+ED",
            backend="gsplat",
        )
        _close(f"batched gsplat rgb {i}", out["gsplat"][0][i, ..., :3], c1[..., :3], **IMG_TOL)
        _close(f"batched gsplat alpha {i}", out["gsplat"][1][i], a1, **IMG_TOL)
        _close(f"batched torch alpha {i}", out["torch"][1][i], a1, rtol=1e-3, atol=1e-3)


@pytest.mark.parametrize("sh_degree,mode", [(None, "RGB+ED"), (3, "RGB"), (3, "RGB+D")])
def test_backend_kernel_sequence_equals_gsplat_rasterization(gs, sh_degree, mode):
    """This package's sequence of gsplat's kernels (no host waits) against gsplat.rasterization
    on the same batched scene: the same images, metas and gradients."""
    from structuregs.render.gsplat_backend import gsplat_call, rasterization_gsplat

    scenes = [_scene(n=1500, n_cam=2, seed=s) for s in (5, 6)]
    stack = lambda k: torch.stack([s[k] for s in scenes])  # noqa: E731
    covars = torch.stack([quat_scale_to_covar(s["quats"], s["scales"]) for s in scenes])
    g = torch.Generator(device="cuda").manual_seed(2)
    n = covars.shape[1]
    colors = (
        torch.rand(2, n, 16, 3, device="cuda", generator=g) * 0.4
        if sh_degree is not None
        else stack("colors")
    )
    bgs = torch.rand(2, 2, 3, device="cuda", generator=g)
    results = []
    for direct in (True, False):
        leaves = [stack("means"), covars, stack("opacities"), colors]
        leaves = [t.clone().requires_grad_() for t in leaves]
        args = (leaves[0], None, None, leaves[2], leaves[3], stack("viewmats"), stack("Ks"))
        kw = dict(
            near_plane=0.01, far_plane=1e10, eps2d=0.3, radius_clip=0.0, sh_degree=sh_degree,
            backgrounds=bgs, render_mode=mode, covars=leaves[1], absgrad=False, tile_size=16,
            rasterize_mode="classic",
        )  # fmt: skip
        size = (scenes[0]["width"], scenes[0]["height"])
        if direct:
            c, a, meta = rasterization_gsplat(*args, *size, **kw)
        else:
            call_args, call_kwargs = gsplat_call(*args, *size, **kw)
            c, a, meta = gs.rasterization(*call_args, **call_kwargs)
        meta["means2d"].retain_grad()
        w = torch.randn(c.shape, device="cuda", generator=torch.Generator("cuda").manual_seed(3))
        ((c * w).sum() + a.sum()).backward()
        results.append((c, a, meta, [t.grad for t in leaves] + [meta["means2d"].grad]))
    (c1, a1, m1, g1), (c2, a2, m2, g2) = results
    torch.testing.assert_close(c1, c2, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(a1, a2, rtol=1e-5, atol=1e-5)
    assert torch.equal(m1["radii"], m2["radii"]) and set(m2) <= set(m1)
    assert torch.equal(m1["isect_offsets"], m2["isect_offsets"])
    for name, x, y in zip(["means", "covars", "opacities", "colors", "means2d"], g1, g2):
        scale = y.abs().max().item()
        torch.testing.assert_close(x / scale, y / scale, rtol=1e-4, atol=1e-5, msg=name)
