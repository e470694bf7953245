import numpy as np
import torch

from structuregs.geometry import axis_angle_matrix as _rot
from structuregs.geometry import matrix_to_quat
from structuregs.model.parts import PartModel
from structuregs.model.rotations import quat_to_rotmat
from structuregs.model.types import OrientedBox


def _boxes():
    return [
        OrientedBox(np.array([0.0, 0.0, 0.0]), _rot([0, 0, 1], 0.3), np.array([0.3, 0.2, 0.25])),
        OrientedBox(np.array([0.35, 0.05, 0.1]), _rot([1, 1, 0], 0.5), np.array([0.05, 0.15, 0.1])),
    ]


def test_world_transform_follows_the_corrected_formula():
    m = PartModel.from_boxes(_boxes(), 7, sh_degree=1, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        m.structure["motion_quat"][:] = torch.tensor(matrix_to_quat(_rot([0, 0, 1], 0.4)))
        m.structure["motion_trans"][:] = torch.tensor([0.1, -0.2, 0.05])
    s, R0, t0 = (x.detach().double() for x in m.box_transform())
    mu = torch.tanh(m.gaussians["means"]).detach().double()
    Rq = quat_to_rotmat(m.gaussians["quats"].detach().double())
    sc = m.gaussians["scales"].detach().double().exp()
    pid = m.part_ids
    for state in (0, 1):
        means, covs = (x.detach().double() for x in m.world(state))
        for j in range(len(pid)):
            k = int(pid[j])
            x0 = R0[k] @ (s[k] * mu[j]) + t0[k]  # R0 (s * mu) + t0, not s * (R0 mu)
            Sc = Rq[j] @ torch.diag(sc[j] ** 2) @ Rq[j].T
            S = torch.diag(s[k])
            C0 = R0[k] @ S @ Sc @ S @ R0[k].T
            if state == 1 and k == 1:
                R1 = torch.tensor(_rot([0, 0, 1], 0.4))
                x0 = R1 @ x0 + torch.tensor([0.1, -0.2, 0.05], dtype=torch.float64)
                C0 = R1 @ C0 @ R1.T
            assert torch.allclose(means[j], x0, atol=1e-5)
            assert torch.allclose(covs[j], C0, atol=1e-6)
    # the base never moves
    R1, t1 = m.motion()
    assert torch.equal(R1[0], torch.eye(3)) and torch.equal(t1[0], torch.zeros(3))


def test_boxes_at_both_states_and_canonical_cube_maps_to_box():
    boxes = _boxes()
    m = PartModel.from_boxes(boxes, 200, sh_degree=0)
    means, _ = m.world(0)
    for k, b in enumerate(boxes):
        pts = means[m.part_ids == k].detach().numpy()
        assert b.contains(pts, pad=1e-5).all()
    c, R, h = m.boxes(0)
    assert np.allclose(c.detach().numpy()[1], boxes[1].center, atol=1e-6)
    assert np.allclose(R.detach().numpy()[1], boxes[1].rotation, atol=1e-6)
    assert np.allclose(h.detach().numpy()[1], boxes[1].half_extents, atol=1e-6)


def test_gradients_reach_T0_and_T1_through_a_render():
    from structuregs.render import rasterization

    rast = rasterization
    m = PartModel.from_boxes(
        _boxes(), 60, sh_degree=0, generator=torch.Generator().manual_seed(1), init_opacity=0.5
    )
    with torch.no_grad():
        m.structure["motion_quat"][:] = torch.tensor(matrix_to_quat(_rot([0, 1, 1], 0.2)))
        m.structure["motion_trans"][:] = torch.tensor([0.02, 0.01, -0.03])
        m.gaussians["sh0"].normal_(0, 1, generator=torch.Generator().manual_seed(2))
    f = 40.0
    K = torch.tensor([[[f, 0, 16.0], [0, f, 16.0], [0, 0, 1]]])
    V = torch.eye(4)[None].clone()
    V[0, 2, 3] = 2.0  # camera 2 m in front of the object, looking along +z
    target = torch.rand(1, 32, 32, 3, generator=torch.Generator().manual_seed(3))
    loss = 0.0
    for state in (0, 1):
        means, covs = m.world(state)
        img, alpha, _ = rast(
            means, None, None, m.opacities(), m.sh()[:, 0] * 0.28 + 0.5, V, K, 32, 32, covars=covs
        )
        loss = loss + (img - target).abs().mean() + alpha.mean()
    loss.backward()
    st = m.structure
    for key in ("box_log_scale", "box_quat", "box_trans"):
        assert st[key].grad is not None, key
        assert (st[key].grad.abs().sum(-1) > 0).all(), f"{key}: every part's T0 gets a gradient"
    for key in ("motion_quat", "motion_trans"):
        assert st[key].grad is not None and st[key].grad.abs().sum() > 0, key
    for key in ("means", "scales", "quats", "opacities", "sh0"):
        assert m.gaussians[key].grad.abs().sum() > 0, key


def test_fit_result_export_is_world_state0_per_part():
    m = PartModel.from_boxes(_boxes(), 30, sh_degree=2, generator=torch.Generator().manual_seed(0))
    fit = m.to_fit_result()
    assert [p.is_base for p in fit.parts] == [True, False]
    assert [len(p.gaussians) for p in fit.parts] == [30, 30]
    assert fit.parts[0].gaussians.sh.shape == (30, 9, 3) and fit.parts[0].gaussians.sh_degree == 2
    means, covs = m.world(0)
    assert np.allclose(fit.parts[1].gaussians.means, means[30:].detach().numpy(), atol=1e-6)
    assert np.allclose(fit.parts[1].gaussians.covars, covs[30:].detach().numpy(), atol=1e-8)
    assert np.allclose(fit.parts[1].motion.R, np.eye(3)) and np.allclose(fit.parts[1].motion.t, 0)
    assert np.allclose(fit.parts[1].box.half_extents, _boxes()[1].half_extents, atol=1e-6)


def test_any_number_of_parts_and_a_single_part():
    boxes = [OrientedBox(np.array([k * 0.1, 0, 0]), np.eye(3), np.ones(3) * 0.1) for k in range(5)]
    m = PartModel.from_boxes(boxes, 10, sh_degree=0)
    assert m.num_parts == 5 and m.counts() == [10] * 5
    assert m.structure["motion_trans"].shape == (4, 3)
    one = PartModel.from_boxes(boxes[:1], 10, sh_degree=0)
    R1, t1 = one.motion()
    assert R1.shape == (1, 3, 3) and one.world(1)[0].shape == (10, 3)


def test_reflection_in_an_init_box_becomes_a_proper_rotation():
    b = OrientedBox(np.zeros(3), np.diag([1.0, 1.0, -1.0]), np.array([0.1, 0.2, 0.3]))
    m = PartModel.from_boxes([b], 5, sh_degree=0)
    R = m.box_transform()[1][0].detach().numpy()
    assert np.isclose(np.linalg.det(R), 1.0, atol=1e-6)


def test_export_from_a_model_trained_with_state1_as_reference():
    """Trained with the capture's states swapped, the export is still state 0 with T1: 0 -> 1."""
    m = PartModel.from_boxes(_boxes(), 20, sh_degree=0, generator=torch.Generator().manual_seed(0))
    Rs = _rot([0.2, 0.1, 1.0], 0.7)
    ts = np.array([0.05, -0.1, 0.2])
    with torch.no_grad():  # the trained motion maps the capture's state 1 to its state 0
        m.structure["motion_quat"][:] = torch.tensor(matrix_to_quat(Rs))
        m.structure["motion_trans"][:] = torch.tensor(ts)
    fit = m.to_fit_result(reference_state=1)
    x1 = m.world(0)[0].detach().double().numpy()  # capture state 1
    x0 = m.world(1)[0].detach().double().numpy()  # capture state 0
    part = fit.parts[1]
    sel = m.part_ids.numpy() == 1
    assert np.allclose(part.gaussians.means, x0[sel], atol=1e-6)
    assert np.allclose(part.motion.apply(part.gaussians.means), x1[sel], atol=1e-5)
    assert np.allclose(part.motion.R @ Rs, np.eye(3), atol=1e-6)
    c, R, h = (x.detach().double().numpy() for x in m.boxes(1))
    assert np.allclose(part.box.center, c[1]) and np.allclose(part.box.rotation, R[1])
    assert part.box.contains(part.gaussians.means, pad=1e-5).all()
    assert np.allclose(fit.parts[0].motion.R, np.eye(3)) and np.allclose(fit.parts[0].motion.t, 0)


def test_sym3_max_eigenvalue_matches_eigvalsh():
    """The closed form that replaces batched eigvalsh (which failed on CUDA at 73k matrices)."""
    from structuregs.model.parts import sym3_max_eigenvalue

    g = torch.Generator().manual_seed(0)
    M = torch.randn(20000, 3, 3, generator=g)
    A = M @ M.transpose(1, 2)
    A[:10] = torch.eye(3) * 2.0  # a triple eigenvalue (p = 0)
    A[10:20] = torch.diag(torch.tensor([1e-8, 1e-6, 3.0]))  # a needle Gaussian
    R = torch.linalg.qr(torch.randn(3, 3, generator=g))[0]
    A[20] = R @ torch.diag(torch.tensor([0.5, 0.5, 0.1])) @ R.T  # a double largest eigenvalue
    ref = torch.linalg.eigvalsh(A.double())[..., -1]
    got = sym3_max_eigenvalue(A).double()
    assert torch.allclose(got, ref, rtol=1e-5, atol=1e-9)
    assert got.shape == (20000,)


def test_both_forms_of_the_part_transforms_agree_with_per_gaussian_indexing_in_value_and_gradient():
    """gaussians_world (index_select; bmm on the CPU, broadcast products on CUDA) against the
    plain per-Gaussian form A[pid] @ ..., at two states at once, gradients included."""
    from structuregs.model.parts import gaussians_world

    g = torch.Generator().manual_seed(3)
    S, K, N = 2, 3, 257
    A0 = torch.randn(S, K, 3, 3, generator=g, dtype=torch.float64)
    b0 = torch.randn(S, K, 3, generator=g, dtype=torch.float64)
    pid = torch.randint(0, K, (N,), generator=g)
    mu0 = torch.randn(N, 3, generator=g, dtype=torch.float64)
    q0 = torch.randn(N, 4, generator=g, dtype=torch.float64)
    ls0 = torch.randn(N, 3, generator=g, dtype=torch.float64) * 0.3 - 2

    def leaves():
        return [t.clone().requires_grad_() for t in (A0, b0, mu0, q0, ls0)]

    def loss(means, covs):
        w = torch.arange(means.numel(), dtype=torch.float64).reshape(means.shape).sin()
        return (means * w).sum() + (covs * covs.roll(1, -1)).sum()

    A, b, mu, q, ls = leaves()
    L = A[:, pid] @ (quat_to_rotmat(q) * ls.exp().unsqueeze(-2))
    ref = ((A[:, pid] @ mu.unsqueeze(-1)).squeeze(-1) + b[:, pid], L @ L.transpose(-1, -2))
    loss(*ref).backward()
    ref_grads = [t.grad for t in (A, b, mu, q, ls)]
    for elementwise in (False, True):
        A, b, mu, q, ls = leaves()
        means, covs = gaussians_world(A, b, pid, mu, q, ls, elementwise=elementwise)
        assert means.shape == (S, N, 3) and covs.shape == (S, N, 3, 3)
        assert torch.allclose(means, ref[0].detach(), atol=1e-12)
        assert torch.allclose(covs, ref[1].detach(), atol=1e-12)
        loss(means, covs).backward()
        for got, want in zip((A.grad, b.grad, mu.grad, q.grad, ls.grad), ref_grads):
            assert torch.allclose(got, want, atol=1e-9)


def test_world_states_is_world_at_each_state():
    m = PartModel.from_boxes(_boxes(), 9, sh_degree=0, generator=torch.Generator().manual_seed(1))
    m.set_motion(1, _rot([0, 1, 0], 0.7), [0.05, 0.0, -0.1])
    means, covs = m.world_states([1, 0])
    for i, state in enumerate((1, 0)):
        m1, c1 = m.world(state)
        assert torch.equal(means[i], m1) and torch.equal(covs[i], c1)
    assert not torch.allclose(means[0], means[1])  # the moved part moved
