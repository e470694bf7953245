"""SAT distance against an exact reference: the Euclidean distance between two boxes from a
bounded least-squares problem (min |(c_i + R_i u) - (c_j + R_j v)| with |u| <= h_i, |v| <= h_j,
scipy's lsq_linear / BVLS, exact for this convex QP)."""

import numpy as np
import pytest
import torch
from scipy.optimize import lsq_linear
from scipy.spatial.transform import Rotation

from structuregs.losses.sat import box_corners, contact_loss, sat_distance, transform_boxes
from structuregs.model.types import OrientedBox

# the reference QP converges to ~1e-10; SAT itself is exact arithmetic in float64
TOL = 1e-7


def true_distance(ci, Ri, hi, cj, Rj, hj) -> float:
    A = np.concatenate([Ri, -Rj], axis=1)
    b = cj - ci
    h = np.concatenate([hi, hj])
    res = lsq_linear(A, b, bounds=(-h, h), method="bvls", tol=1e-14)
    return float(np.linalg.norm(A @ res.x - b))


def sat_np(ci, Ri, hi, cj, Rj, hj) -> float:
    def t(a):
        return torch.as_tensor(np.asarray(a), dtype=torch.float64)

    return sat_distance(t(ci), t(Ri), t(hi), t(cj), t(Rj), t(hj)).item()


def random_pairs(n, seed, spread):
    rng = np.random.default_rng(seed)
    rots = Rotation.random(2 * n, random_state=seed).as_matrix()
    for k in range(n):
        hi, hj = rng.uniform(0.05, 0.6, 3), rng.uniform(0.05, 0.6, 3)
        yield np.zeros(3), rots[2 * k], hi, rng.normal(size=3) * spread, rots[2 * k + 1], hj


def test_sign_and_lower_bound_on_random_rotated_pairs():
    n_sep = n_ovl = 0
    for spread in (0.4, 1.0, 2.0):
        for pair in random_pairs(150, seed=int(spread * 10), spread=spread):
            d = sat_np(*pair)
            dist = true_distance(*pair)
            if dist > 1e-6:  # separated: SAT finds a separating axis, and is a lower bound
                n_sep += 1
                assert d > 0, (d, dist)
                assert d <= dist + TOL, (d, dist)
            else:  # intersecting (or touching): no separating axis
                n_ovl += 1
                assert d <= TOL, (d, dist)
    assert n_sep > 100 and n_ovl > 100  # both regimes exercised


def test_overlapping_when_a_center_is_inside():
    for ci, Ri, hi, cj, Rj, hj in random_pairs(50, seed=7, spread=0.0):
        cj = ci + Ri @ (0.5 * hi * np.array([1, -1, 0.3]))  # inside box i
        assert sat_np(ci, Ri, hi, cj, Rj, hj) < 0


def test_touching_pairs_are_zero():
    rng = np.random.default_rng(3)
    for k, (ci, Ri, hi, _, Rj, hj) in enumerate(random_pairs(40, seed=11, spread=1.0)):
        # box j, arbitrarily rotated, touches the +x face of box i with one vertex (or an edge)
        n = Ri[:, 0]
        corners_j = OrientedBox(np.zeros(3), Rj, hj).corners()
        support = corners_j[np.argmin(corners_j @ n)]  # vertex of j furthest along -n
        lateral = Ri[:, 1:] @ (rng.uniform(-0.3, 0.3, 2) * hi[1:])
        target = ci + n * hi[0] + lateral  # a point inside the +x face of i
        cj = target - support
        if k % 2:  # also the face-to-face case: same orientation, flush faces
            Rj = Ri
            cj = ci + n * (hi[0] + hj[0]) + lateral
        assert true_distance(ci, Ri, hi, cj, Rj, hj) < 1e-7
        assert sat_np(ci, Ri, hi, cj, Rj, hj) == pytest.approx(0.0, abs=1e-9)


def test_equals_euclidean_for_axis_aligned_face_separated_pairs():
    rng = np.random.default_rng(5)
    I = np.eye(3)
    for _ in range(100):
        hi, hj = rng.uniform(0.1, 0.5, 3), rng.uniform(0.1, 0.5, 3)
        axis = rng.integers(3)
        gap = rng.uniform(0.01, 1.0)
        cj = rng.uniform(-0.05, 0.05, 3)  # projections on the other two axes overlap
        cj[axis] = (hi[axis] + hj[axis] + gap) * rng.choice([-1, 1])
        d = sat_np(np.zeros(3), I, hi, cj, I, hj)
        assert d == pytest.approx(gap, abs=1e-12)
        assert d == pytest.approx(true_distance(np.zeros(3), I, hi, cj, I, hj), abs=TOL)


def test_corner_separated_is_a_strict_lower_bound():
    I = np.eye(3)
    h = np.full(3, 0.5)
    cj = np.array([1.3, 1.3, 1.3])  # gap 0.3 along each axis: corner to corner
    d = sat_np(np.zeros(3), I, h, cj, I, h)
    assert d == pytest.approx(0.3, abs=1e-12)
    assert true_distance(np.zeros(3), I, h, cj, I, h) == pytest.approx(0.3 * np.sqrt(3), abs=TOL)


def test_batched_broadcast_and_symmetry():
    pairs = list(random_pairs(20, seed=1, spread=1.5))
    cols = [torch.tensor(np.stack(x), dtype=torch.float64) for x in zip(*pairs)]
    d = sat_distance(*cols)
    assert d.shape == (20,)
    ref = [sat_np(*p) for p in pairs]
    assert d.numpy() == pytest.approx(ref, abs=1e-12)
    ci, Ri, hi, cj, Rj, hj = cols
    assert sat_distance(cj, Rj, hj, ci, Ri, hi).numpy() == pytest.approx(d.numpy(), abs=1e-12)


def test_gradients_finite_for_parallel_boxes_and_gradcheck():
    # identical orientations: 9 cross products vanish -> masked, gradients stay finite
    R = torch.eye(3, dtype=torch.float64, requires_grad=True)
    c = torch.tensor([1.5, 0.1, 0.0], dtype=torch.float64, requires_grad=True)
    h = torch.tensor([0.5, 0.5, 0.5], dtype=torch.float64, requires_grad=True)
    d = sat_distance(
        torch.zeros(3, dtype=torch.float64), torch.eye(3, dtype=torch.float64), h, c, R, h
    )
    d.backward()
    assert d.item() == pytest.approx(0.5)
    for t in (R, c, h):
        assert torch.isfinite(t.grad).all()
    assert c.grad.tolist() == pytest.approx([1.0, 0.0, 0.0])
    assert h.grad.tolist() == pytest.approx([-2.0, 0.0, 0.0])
    # generic rotated, separated configuration: analytic gradient = finite differences
    Ri = torch.tensor(Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix())
    Rj = torch.tensor(Rotation.from_rotvec([-0.4, 0.7, 0.1]).as_matrix())
    args = (
        torch.tensor([0.1, 0.2, -0.1], dtype=torch.float64, requires_grad=True),
        Ri,
        torch.tensor([0.4, 0.3, 0.2], dtype=torch.float64, requires_grad=True),
        torch.tensor([1.4, 0.5, 0.3], dtype=torch.float64, requires_grad=True),
        Rj,
        torch.tensor([0.3, 0.2, 0.25], dtype=torch.float64, requires_grad=True),
    )
    assert torch.autograd.gradcheck(sat_distance, args)


def test_contact_loss_penalizes_separation_only():
    I = torch.eye(3, dtype=torch.float64).expand(3, 3, 3)
    h = torch.full((3, 3), 0.5, dtype=torch.float64)
    # base at the origin, part 1 overlapping it (drawer inside), part 2 separated by 0.2 along y
    c = torch.tensor(
        [[0.0, 0, 0], [0.3, 0, 0], [0.0, 1.2, 0]], dtype=torch.float64, requires_grad=True
    )
    L = contact_loss(c, I, h)
    assert L.item() == pytest.approx(0.2**2)
    L.backward()
    assert c.grad[1].abs().max() == 0  # overlap is free
    assert c.grad[2, 1] > 0  # descending pulls part 2 towards the base
    assert c.grad[0, 1] < 0
    assert contact_loss(c, I, h, pairs=[(0, 1)]).item() == 0.0
    with pytest.raises(ValueError, match="pairs"):
        contact_loss(c, I, h, pairs=[(0, 3)])


def test_box_corners_match_oriented_box_and_state1_transform():
    R = Rotation.from_rotvec([0.2, 0.4, -0.3]).as_matrix()
    box = OrientedBox(np.array([0.1, 0.2, 0.3]), R, np.array([0.3, 0.2, 0.1]))
    ours = box_corners(torch.tensor(box.center), torch.tensor(R), torch.tensor(box.half_extents))
    assert ours.numpy() == pytest.approx(box.corners(), abs=1e-12)
    R1 = torch.tensor(Rotation.from_rotvec([0, 0, 0.7]).as_matrix())[None]
    t1 = torch.tensor([[0.5, 0.0, -0.2]], dtype=torch.float64)
    c1, Rb1 = transform_boxes(torch.tensor(box.center)[None], torch.tensor(R)[None], R1, t1)
    moved = box_corners(c1, Rb1, torch.tensor(box.half_extents)[None])[0]
    expect = ours @ R1[0].T + t1[0]
    assert moved.numpy() == pytest.approx(expect.numpy(), abs=1e-12)
