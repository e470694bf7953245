"""The torch backend against closed forms, a sequential reference compositor and finite differences."""

from __future__ import annotations

import math

import pytest
import torch
from render_scenes import intrinsics, random_scene

from structuregs.render import (
    RenderError,
    quat_scale_to_covar,
    rasterization,
    resolve_backend,
    rgb_to_sh,
    sh_to_rgb,
    torch_backend,
)
from structuregs.render.geometry import project_gaussians
from structuregs.render.reference import rasterize_to_pixels_reference
from structuregs.render.sh import SH_C0, SH_C1
from structuregs.render.torch_backend import rasterize_to_pixels

# float32 sums of a few hundred terms, compared with float64 closed forms
F32_ATOL = 2e-5
W = H = 16


def _one_gaussian(mean, scale, opacity, color=(1.0, 0.5, 0.25), dtype=torch.float32):
    return {
        "means": torch.tensor([mean], dtype=dtype),
        "quats": torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=dtype),
        "scales": torch.tensor([[scale, scale, scale]], dtype=dtype),
        "opacities": torch.tensor([opacity], dtype=dtype),
        "colors": torch.tensor([color], dtype=dtype),
        "viewmats": torch.eye(4, dtype=dtype)[None],
        "Ks": torch.tensor([[[20.0, 0.0, 8.0], [0.0, 20.0, 8.0], [0.0, 0.0, 1.0]]], dtype=dtype),
    }


def _render(s, **kw):
    return rasterization(
        s["means"],
        s["quats"],
        s["scales"],
        s["opacities"],
        s["colors"],
        s["viewmats"],
        s["Ks"],
        s.get("width", W),
        s.get("height", H),
        backend="torch",
        **kw,
    )


def test_single_gaussian_footprint_is_the_closed_form_2d_gaussian():
    # mean projects to pixel (10, 5)'s center: u = f x / z + cx = 10.5, v = 5.5
    z, f = 2.0, 20.0
    s = _one_gaussian([(10.5 - 8.0) * z / f, (5.5 - 8.0) * z / f, z], scale=0.05, opacity=0.8)
    colors, alphas, meta = _render(s)
    # the EWA footprint of an isotropic Gaussian on the optical axis region: sigma2d^2 = (f s / z)^2
    # times the Jacobian's shear (exact below via the full J), plus eps2d = 0.3 on the diagonal
    x, y = s["means"][0, 0].item(), s["means"][0, 1].item()
    jac = torch.tensor(
        [[f / z, 0.0, -f * x / z**2], [0.0, f / z, -f * y / z**2]], dtype=torch.float64
    )
    cov2d = jac @ (0.05**2 * torch.eye(3, dtype=torch.float64)) @ jac.T + 0.3 * torch.eye(
        2, dtype=torch.float64
    )
    conic = torch.linalg.inv(cov2d)
    ys, xs = torch.meshgrid(torch.arange(H) + 0.5, torch.arange(W) + 0.5, indexing="ij")
    d = torch.stack([xs - 10.5, ys - 5.5], -1).double()
    sigma = 0.5 * torch.einsum("hwi,ij,hwj->hw", d, conic, d)
    expect = (0.8 * torch.exp(-sigma)).clamp(max=0.999)
    expect = torch.where(expect >= 1 / 255, expect, torch.zeros_like(expect))
    torch.testing.assert_close(alphas[0, ..., 0].double(), expect, atol=F32_ATOL, rtol=1e-5)
    assert alphas[0, 5, 10, 0].item() == pytest.approx(0.8, abs=1e-6)
    assert torch.argmax(alphas[0, ..., 0]).item() == 5 * W + 10
    torch.testing.assert_close(colors[0], alphas[0] * s["colors"][0], atol=F32_ATOL, rtol=1e-5)
    assert meta["radii"].shape == (1, 1, 2) and meta["radii"].dtype == torch.int32
    # opacity-aware radius, as gsplat: ceil(min(3.33, sqrt(2 ln(255 o))) * sqrt(cov_xx))
    ext = min(3.33, math.sqrt(2 * math.log(0.8 * 255)))
    assert meta["radii"][0, 0].tolist() == [
        math.ceil(ext * math.sqrt(cov2d[0, 0])),
        math.ceil(ext * math.sqrt(cov2d[1, 1])),
    ]
    torch.testing.assert_close(meta["means2d"][0, 0], torch.tensor([10.5, 5.5]))


def test_alpha_is_clamped_at_0999_and_pixels_stop_before_t_reaches_1e4():
    s = _one_gaussian([0.05, 0.05, 2.0], scale=0.2, opacity=0.99999)  # center of pixel (8, 8)
    _, alphas, _ = _render(s)
    assert alphas.max().item() == pytest.approx(0.999, abs=1e-7)
    # two stacked opaque Gaussians: after the first, T = 1e-3; the second would take T to 1e-6 <= 1e-4,
    # so gsplat stops before it (exclusive): alpha stays 0.999 and the color is the front one's.
    two = _one_gaussian([0.05, 0.05, 2.0], scale=0.2, opacity=0.99999, color=(1.0, 0.0, 0.0))
    two = {k: torch.cat([v, v]) if k not in ("viewmats", "Ks") else v for k, v in two.items()}
    two["means"][1] = torch.tensor([0.0375, 0.0375, 1.5])  # in front, same pixel center
    two["colors"][1] = torch.tensor([0.0, 1.0, 0.0])
    bg = torch.tensor([[0.0, 0.0, 1.0]])
    colors, alphas, _ = _render(two, backgrounds=bg)
    c = colors[0, 8, 8]
    assert alphas[0, 8, 8, 0].item() == pytest.approx(0.999, abs=1e-6)
    torch.testing.assert_close(c, torch.tensor([0.0, 0.999, 0.001]), atol=1e-6, rtol=0)


def test_background_is_added_with_the_remaining_transmittance():
    s = _one_gaussian([0.0, 0.0, 2.0], scale=0.05, opacity=0.6)
    bg = torch.tensor([[0.2, 0.4, 0.9]])
    colors, alphas, _ = _render(s, backgrounds=bg)
    expect = alphas[0] * s["colors"][0] + (1 - alphas[0]) * bg[0]
    torch.testing.assert_close(colors[0], expect, atol=1e-6, rtol=1e-6)
    # corner pixel: no Gaussian reaches it, pure background
    torch.testing.assert_close(colors[0, 0, 0], bg[0])


def test_expected_depth_of_one_and_two_gaussians():
    one = _one_gaussian([0.0, 0.0, 2.0], scale=0.1, opacity=0.7)
    colors, alphas, _ = _render(one, render_mode="RGB+ED")
    assert colors.shape == (1, H, W, 4)
    covered = alphas[0, ..., 0] > 0
    torch.testing.assert_close(
        colors[0, ..., 3][covered], torch.full_like(colors[0, ..., 3][covered], 2.0)
    )
    assert (colors[0, ..., 3][~covered] == 0).all()

    # two at the center pixel: front z=1.5 (a1), back z=3 (a2); listed back first to test sorting
    two = _one_gaussian([0.075, 0.075, 3.0], scale=0.2, opacity=0.5)
    two = {k: torch.cat([v, v]) if k not in ("viewmats", "Ks") else v for k, v in two.items()}
    two["means"][1] = torch.tensor([0.0, 0.0, 1.5])  # a little off the pixel center
    two["opacities"][1] = 0.4
    ed, alphas, meta = _render(two, render_mode="ED")
    d, _, _ = _render(two, render_mode="D")
    p = project_gaussians(
        two["means"],
        quat_scale_to_covar(two["quats"], two["scales"]),
        two["viewmats"],
        two["Ks"],
        W,
        H,
    )
    px = torch.tensor([8.5, 8.5])
    a = []
    for g in range(2):
        dlt = p.means2d[0, g] - px
        cc = p.conics[0, g]
        sig = 0.5 * (cc[0] * dlt[0] ** 2 + cc[2] * dlt[1] ** 2) + cc[1] * dlt[0] * dlt[1]
        a.append((two["opacities"][g] * torch.exp(-sig)).item())
    w_front, w_back = a[1], a[0] * (1 - a[1])
    expect = (w_front * 1.5 + w_back * 3.0) / (w_front + w_back)
    assert ed[0, 8, 8, 0].item() == pytest.approx(expect, rel=1e-5)
    assert alphas[0, 8, 8, 0].item() == pytest.approx(w_front + w_back, rel=1e-5)
    assert d[0, 8, 8, 0].item() == pytest.approx(w_front * 1.5 + w_back * 3.0, rel=1e-5)
    assert meta["depths"][0].tolist() == pytest.approx([3.0, 1.5])


def test_empty_scene_renders_the_background():
    s = _one_gaussian([0.0, 0.0, -2.0], scale=0.1, opacity=0.9)  # behind the camera
    bg = torch.tensor([[0.3, 0.2, 0.1]])
    colors, alphas, meta = _render(s, backgrounds=bg, render_mode="RGB+ED")
    assert (alphas == 0).all()
    torch.testing.assert_close(colors[0, ..., :3], bg[0].expand(H, W, 3))
    assert (colors[..., 3] == 0).all()
    assert (meta["radii"] == 0).all()
    # and zero Gaussians at all
    z = {k: (v[:0] if k not in ("viewmats", "Ks") else v) for k, v in s.items()}
    colors, alphas, _ = _render(z, backgrounds=bg)
    assert colors.shape == (1, H, W, 3) and (alphas == 0).all()


@pytest.mark.parametrize("max_pairs", [1 << 22, 300])
def test_fast_compositor_matches_sequential_reference(max_pairs, monkeypatch):
    sc = random_scene(
        60, n_cam=2, width=20, height=14, seed=3, dtype=torch.float64, log_scale=(-3.0, -1.5)
    )
    sc["opacities"] = sc["opacities"] * 0 + 0.97  # many pixels reach T <= 1e-4
    cov = quat_scale_to_covar(sc["quats"], sc["scales"])
    p = project_gaussians(
        sc["means"], cov, sc["viewmats"], sc["Ks"], 20, 14, opacities=sc["opacities"]
    )
    inputs = [
        p.means2d.detach(),
        p.conics.detach(),
        torch.rand(2, 60, 4, dtype=torch.float64),
        torch.rand(2, 60, dtype=torch.float64) * 0.5 + 0.5,
        torch.rand(2, 4, dtype=torch.float64),
    ]
    inputs = [t.clone().requires_grad_() for t in inputs]
    m2d, con, col, opa, bg = inputs
    got = rasterize_to_pixels(
        m2d, con, col, opa, p.radii, p.depths, 20, 14, backgrounds=bg, max_pairs=max_pairs
    )
    ref = rasterize_to_pixels_reference(
        m2d, con, col, opa, p.radii, p.depths, 20, 14, backgrounds=bg
    )
    with monkeypatch.context() as m:  # without the stop rule the result must differ
        m.setattr(torch_backend, "LOG_T_STOP", -math.inf)
        no_stop = rasterize_to_pixels(m2d, con, col, opa, p.radii, p.depths, 20, 14, backgrounds=bg)
    assert (no_stop[1] - ref[1]).abs().max() > 1e-6, "scene should exercise the T <= 1e-4 stop"
    for a, b in zip(got, ref):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=1e-10)
    gen = torch.Generator().manual_seed(1)
    v_c, v_a = (
        torch.randn(got[0].shape, generator=gen, dtype=torch.float64),
        torch.randn(got[1].shape, generator=gen, dtype=torch.float64),
    )
    g1 = torch.autograd.grad((got[0] * v_c).sum() + (got[1] * v_a).sum(), inputs)
    g2 = torch.autograd.grad((ref[0] * v_c).sum() + (ref[1] * v_a).sum(), inputs)
    for name, a, b in zip(["means2d", "conics", "colors", "opacities", "backgrounds"], g1, g2):
        torch.testing.assert_close(a, b, atol=1e-10, rtol=1e-8, msg=name)
        assert b.abs().max() > 0, name


def test_gradcheck_end_to_end_float64():
    sc = random_scene(
        4, n_cam=2, width=8, height=8, seed=5, dtype=torch.float64, log_scale=(-1.6, -1.2)
    )
    bg = torch.tensor([[0.1, 0.2, 0.3], [0.5, 0.5, 0.5]], dtype=torch.float64)

    def f(means, quats, scales, opacities, colors):
        c, a, _ = rasterization(
            means,
            quats,
            scales,
            opacities,
            colors,
            sc["viewmats"],
            sc["Ks"],
            8,
            8,
            backgrounds=bg,
            render_mode="RGB+ED",
            backend="torch",
        )
        return c, a

    args = [
        sc[k].clone().requires_grad_() for k in ("means", "quats", "scales", "opacities", "colors")
    ]
    _c, a = f(*args)
    assert (a > 0.05).float().mean() > 0.3, "Gaussians must cover the images for a meaningful check"
    assert torch.autograd.gradcheck(f, args, eps=1e-6, atol=1e-5, rtol=1e-4, fast_mode=True)


def test_full_covariances_match_quats_and_scales_and_get_gradients():
    sc = random_scene(30, seed=2)
    cov = quat_scale_to_covar(sc["quats"], sc["scales"]).requires_grad_()
    c1, a1, _ = _render(sc)
    c2, a2, _ = rasterization(
        sc["means"],
        None,
        None,
        sc["opacities"],
        sc["colors"],
        sc["viewmats"],
        sc["Ks"],
        W,
        H,
        covars=cov,
        backend="torch",
    )
    torch.testing.assert_close(c1, c2)
    torch.testing.assert_close(a1, a2)
    c2.sum().backward()
    assert cov.grad is not None and cov.grad.abs().sum() > 0


def test_batch_of_cameras_equals_cameras_one_by_one():
    sc = random_scene(50, n_cam=3, seed=4)
    bg = torch.rand(3, 3)
    colors, alphas, meta = _render(sc, backgrounds=bg, render_mode="RGB+D")
    assert (
        colors.shape == (3, H, W, 4)
        and meta["means2d"].shape == (3, 50, 2)
        and meta["n_cameras"] == 3
    )
    for c in range(3):
        one = dict(sc, viewmats=sc["viewmats"][c : c + 1], Ks=sc["Ks"][c : c + 1])
        c1, a1, _ = _render(one, backgrounds=bg[c : c + 1], render_mode="RGB+D")
        torch.testing.assert_close(colors[c : c + 1], c1)
        torch.testing.assert_close(alphas[c : c + 1], a1)


def test_sh_degree_zero_equals_plain_colors_and_degree_one_is_view_dependent():
    sc = random_scene(30, seed=6)
    c_rgb, a_rgb, _ = _render(sc)
    sh = rgb_to_sh(sc["colors"])[:, None, :]  # [N, 1, 3]
    torch.testing.assert_close(sh_to_rgb(sh[:, 0]), sc["colors"])
    c_sh, a_sh, _ = _render(dict(sc, colors=sh), sh_degree=0)
    torch.testing.assert_close(c_sh, c_rgb, atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(a_sh, a_rgb)
    # degree 1 at a Gaussian straight ahead of the camera: dir = +z of the camera = +z world here
    s = _one_gaussian([0.0, 0.0, 2.0], scale=0.1, opacity=0.9)
    coeffs = torch.zeros(1, 4, 3)
    coeffs[0, 0] = rgb_to_sh(torch.tensor([0.2, 0.2, 0.2]))
    coeffs[0, 2] = torch.tensor([0.3, -0.3, 0.0])  # the z basis (+C1 z)
    coeffs[0, 1] = torch.tensor([5.0, 5.0, 5.0])  # the y basis: zero on the axis
    colors, alphas, _ = _render(dict(s, colors=coeffs), sh_degree=1)
    expect = torch.clamp(torch.tensor([0.2 + 0.3 * SH_C1, 0.2 - 0.3 * SH_C1, 0.2]), min=0)
    torch.testing.assert_close(colors[0, 8, 8] / alphas[0, 8, 8], expect, atol=1e-5, rtol=1e-5)
    # clamp at 0 as gsplat: a very negative DC gives black, not negative color
    coeffs[0, 0] = -10.0
    colors, _, _ = _render(dict(s, colors=coeffs), sh_degree=1)
    assert colors.min().item() >= 0.0
    assert pytest.approx(0.5 / math.sqrt(math.pi)) == SH_C0


def test_means2d_retains_screen_space_gradients_for_densification():
    sc = random_scene(30, seed=7)
    sc["means"].requires_grad_()
    colors, alphas, meta = _render(sc)
    meta["means2d"].retain_grad()
    (colors.sum() + alphas.sum()).backward()
    g = meta["means2d"].grad
    assert g.shape == (2, 30, 2)
    visible = (meta["radii"] > 0).all(-1)
    assert g[visible].abs().sum() > 0 and (g[~visible] == 0).all()
    assert sc["means"].grad.abs().sum() > 0
    assert meta["opacities"].shape == (2, 30) and meta["width"] == W and meta["height"] == H


def test_large_image_in_bands_matches_one_band(monkeypatch):
    sc = random_scene(300, n_cam=1, width=200, height=200, seed=8)
    sc["means"].requires_grad_()
    a, aa, _ = _render(dict(sc, width=200, height=200))
    seen = []
    real_bands = torch_backend._bands
    monkeypatch.setattr(
        torch_backend, "_bands", lambda *args: seen.append(real_bands(*args)) or seen[-1]
    )
    b, bb, _ = _render(dict(sc, width=200, height=200), max_pairs=40_000)  # several bands of rows
    assert len(seen[0]) >= 5 and seen[0][0][0] == 0 and seen[0][-1][1] == 200
    torch.testing.assert_close(a, b)
    torch.testing.assert_close(aa, bb)
    (ga,) = torch.autograd.grad(a.sum(), sc["means"])
    (gb,) = torch.autograd.grad(b.sum(), sc["means"])
    torch.testing.assert_close(ga, gb, atol=1e-5, rtol=1e-4)
    assert aa.max() > 0.5


def test_backend_choice_and_bad_arguments(monkeypatch):
    cpu = torch.device("cpu")
    monkeypatch.delenv("STRUCTUREGS_BACKEND", raising=False)
    assert resolve_backend("auto", cpu) == "torch"
    with pytest.raises(RenderError, match="needs CUDA tensors"):
        resolve_backend("gsplat", cpu)
    monkeypatch.setenv("STRUCTUREGS_BACKEND", "gsplat")
    with pytest.raises(RenderError, match="STRUCTUREGS_BACKEND"):
        resolve_backend("auto", cpu)
    assert resolve_backend("torch", cpu) == "torch"  # an explicit argument wins over the variable
    monkeypatch.setenv("STRUCTUREGS_BACKEND", "cuda-please")
    with pytest.raises(RenderError, match="not one of"):
        resolve_backend("auto", cpu)
    monkeypatch.delenv("STRUCTUREGS_BACKEND")
    sc = random_scene(5)
    with pytest.raises(RenderError, match="backend must be one of"):
        _render(sc, backend="vulkan") if False else rasterization(
            sc["means"],
            sc["quats"],
            sc["scales"],
            sc["opacities"],
            sc["colors"],
            sc["viewmats"],
            sc["Ks"],
            W,
            H,
            backend="vulkan",
        )
    with pytest.raises(RenderError, match=r"opacities must have shape \[5\]"):
        _render(dict(sc, opacities=sc["opacities"][:, None]))
    with pytest.raises(RenderError, match="render_mode"):
        _render(sc, render_mode="RGBD")
    with pytest.raises(RenderError, match="sh_degree"):
        _render(dict(sc, colors=torch.zeros(5, 4, 3)), sh_degree=2)


def test_quat_scale_to_covar():
    q = torch.tensor(
        [[2.0, 0.0, 0.0, 0.0], [math.cos(0.5), 0.0, 0.0, math.sin(0.5)]]
    )  # identity (unnormalized), 1 rad about z
    s = torch.tensor([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])
    cov = quat_scale_to_covar(q, s)
    torch.testing.assert_close(cov[0], torch.diag(torch.tensor([1.0, 4.0, 9.0])))
    r = torch.tensor(
        [[math.cos(1.0), -math.sin(1.0), 0.0], [math.sin(1.0), math.cos(1.0), 0.0], [0.0, 0.0, 1.0]]
    )
    torch.testing.assert_close(cov[1], r @ torch.diag(torch.tensor([1.0, 4.0, 9.0])) @ r.T)


def test_intrinsics_helper_is_sane():
    k = intrinsics(16, 16, fov_deg=90.0)
    assert k[0, 0].item() == pytest.approx(8.0)


def test_backward_can_run_twice_with_retain_graph():
    sc = random_scene(20, seed=9)
    sc["opacities"].requires_grad_()
    colors, _, _ = _render(sc)
    (g1,) = torch.autograd.grad(colors.sum(), sc["opacities"], retain_graph=True)
    (g2,) = torch.autograd.grad(colors.sum(), sc["opacities"])
    torch.testing.assert_close(g1, g2)
    assert g1.abs().sum() > 0


def test_meta_feeds_gsplat_default_strategy_on_cpu():
    gsplat = pytest.importorskip("gsplat")
    sc = random_scene(40, seed=10)
    params = torch.nn.ParameterDict(
        {
            k: torch.nn.Parameter(sc[k].clone())
            for k in ("means", "quats", "scales", "opacities", "colors")
        }
    )
    optimizers = {k: torch.optim.Adam([p], lr=1e-3) for k, p in params.items()}
    strategy = gsplat.DefaultStrategy(refine_start_iter=100, verbose=False)
    strategy.check_sanity(params, optimizers)
    state = strategy.initialize_state()
    colors, alphas, meta = rasterization(
        params["means"],
        params["quats"],
        params["scales"],
        params["opacities"],
        params["colors"],
        sc["viewmats"],
        sc["Ks"],
        W,
        H,
        packed=False,
        backend="torch",
    )
    strategy.step_pre_backward(params, optimizers, state, 0, meta)
    (colors.sum() + alphas.sum()).backward()
    strategy.step_post_backward(params, optimizers, state, 0, meta, packed=False)
    seen = (meta["radii"] > 0).all(-1).any(0)
    assert seen.sum() > 10
    assert (state["grad2d"][seen] > 0).all() and (state["count"][seen] > 0).all()
    assert (state["count"][~seen] == 0).all()


def test_needle_gaussians_rotated_in_the_image_match_the_reference():
    # thin, long Gaussians at 30/45/60 deg in the image plane: their pixel sets are far from boxes
    ang = torch.tensor([math.pi / 6, math.pi / 4, math.pi / 3], dtype=torch.float64)
    quats = torch.stack(
        [torch.cos(ang / 2), 0 * ang, 0 * ang, torch.sin(ang / 2)], -1
    )  # about the view axis
    scales = torch.tensor([[0.4, 0.004, 0.004]], dtype=torch.float64).expand(3, 3)
    means = torch.tensor(
        [[0.0, 0.0, 2.0], [0.1, -0.1, 2.5], [-0.1, 0.05, 3.0]], dtype=torch.float64
    )
    vm = torch.eye(4, dtype=torch.float64)[None]
    ks = intrinsics(32, 24, dtype=torch.float64)[None]
    opac = torch.tensor([0.9, 0.6, 0.3], dtype=torch.float64)
    p = project_gaussians(means, quat_scale_to_covar(quats, scales), vm, ks, 32, 24, opacities=opac)
    col = torch.rand(1, 3, 3, dtype=torch.float64)
    got = rasterize_to_pixels(p.means2d, p.conics, col, opac[None], p.radii, p.depths, 32, 24)
    ref = rasterize_to_pixels_reference(
        p.means2d, p.conics, col, opac[None], p.radii, p.depths, 32, 24
    )
    torch.testing.assert_close(got[1], ref[1], atol=1e-12, rtol=0)
    torch.testing.assert_close(got[0], ref[0], atol=1e-12, rtol=0)
    assert ((ref[1] > 0).sum() > 40) and ((ref[1] > 0).float().mean() < 0.5)


def test_per_camera_colors_and_antialiased_compensation():
    sc = random_scene(30, n_cam=2, seed=11)
    per_cam = torch.stack([sc["colors"], 1.0 - sc["colors"]])  # [C, N, 3]
    both, _, _ = _render(dict(sc, colors=per_cam))
    first, _, _ = _render(sc)
    torch.testing.assert_close(both[0], first[0])
    assert (both[1] - first[1]).abs().max() > 0.05
    # antialiased: opacity times sqrt(det(cov2d) / det(cov2d + eps2d I)), gsplat's compensation
    s = _one_gaussian([0.05, 0.05, 2.0], scale=0.02, opacity=0.9)  # center of pixel (8, 8)
    _, alphas, meta = _render(s, rasterize_mode="antialiased")
    var = (20.0 * 0.02 / 2.0) ** 2  # footprint near the axis, in px^2 (off-axis terms ~1e-3)
    comp = var / (var + 0.3)  # sqrt of the determinant ratio (two equal axes)
    assert alphas[0, 8, 8, 0].item() == pytest.approx(0.9 * comp, rel=2e-3)
    assert meta["opacities"][0, 0].item() == pytest.approx(0.9 * comp, rel=2e-3)


def _two_scenes(sh: bool = False):
    a = random_scene(300, n_cam=2, width=24, height=20, seed=3)
    b = random_scene(300, n_cam=2, width=24, height=20, seed=4)
    covs = [quat_scale_to_covar(s["quats"], s["scales"]) for s in (a, b)]
    g = torch.Generator().manual_seed(5)
    colors = [torch.rand(300, 4, 3, generator=g) * 0.5 if sh else s["colors"] for s in (a, b)]
    return a, b, covs, colors


@pytest.mark.parametrize("sh", [False, True])
def test_batched_scenes_match_one_by_one(sh):
    """means [B, N, 3] (gsplat 1.5's batch layout) renders B independent scenes: outputs and
    gradients equal B separate calls; meta gains the batch dimension."""
    a, b, covs, colors = _two_scenes(sh)
    kw = {"sh_degree": 1 if sh else None, "render_mode": "RGB+ED", "backend": "torch"}
    bgs = torch.tensor([[0.2, 0.1, 0.0], [0.0, 0.3, 0.1]])
    leaves = [
        torch.stack([a["means"], b["means"]]).requires_grad_(),
        torch.stack(colors).requires_grad_(),
    ]
    c, al, meta = rasterization(
        leaves[0],
        None,
        None,
        torch.stack([a["opacities"], b["opacities"]]),
        leaves[1],
        torch.stack([a["viewmats"], b["viewmats"]]),
        torch.stack([a["Ks"], b["Ks"]]),
        24,
        20,
        covars=torch.stack(covs),
        backgrounds=torch.stack([bgs, bgs]),
        **kw,
    )
    assert c.shape == (2, 2, 20, 24, 4) and al.shape == (2, 2, 20, 24, 1)
    assert meta["means2d"].shape == (2, 2, 300, 2) and meta["radii"].shape == (2, 2, 300, 2)
    assert meta["n_batches"] == 2 and meta["n_cameras"] == 2
    w = torch.randn(c.shape, generator=torch.Generator().manual_seed(6))
    ((c * w).sum() + al.sum()).backward()
    assert al.amax() > 0.5  # something is drawn
    for i, s in enumerate((a, b)):
        m = s["means"].clone().requires_grad_()
        col = colors[i].clone().requires_grad_()
        c1, a1, meta1 = rasterization(
            m,
            None,
            None,
            s["opacities"],
            col,
            s["viewmats"],
            s["Ks"],
            24,
            20,
            covars=covs[i],
            backgrounds=bgs,
            **kw,
        )
        torch.testing.assert_close(c[i], c1)
        torch.testing.assert_close(al[i], a1)
        torch.testing.assert_close(meta["radii"][i], meta1["radii"])
        ((c1 * w[i]).sum() + a1.sum()).backward()
        torch.testing.assert_close(leaves[0].grad[i], m.grad)
        torch.testing.assert_close(leaves[1].grad[i], col.grad)


def test_batched_scenes_reject_mismatched_batch():
    a, b, covs, colors = _two_scenes()
    with pytest.raises(RenderError, match="viewmats must have the batch dimensions"):
        rasterization(
            torch.stack([a["means"], b["means"]]),
            None,
            None,
            torch.stack([a["opacities"], b["opacities"]]),
            torch.stack(colors),
            a["viewmats"],
            a["Ks"],
            24,
            20,
            covars=torch.stack(covs),
            backend="torch",
        )
