import math

import numpy as np
import pytest
import torch

from helpers.synth import drawer_capture
from structuregs.model.parts import PartModel  # noqa: E402
from structuregs.train.data import prepare_state  # noqa: E402
from structuregs.train.motion_search import candidate_motions, search_motions  # noqa: E402
from structuregs.train.objective import render_rgb  # noqa: E402


def _model_from_scene(cap, boxes):
    """A part model holding the scene's own Gaussians (as a well-trained reference state would)."""
    m = PartModel.from_boxes(boxes, 1, sh_degree=0)
    means, scales, sh0, pids = [], [], [], []
    for k, (pts, sigma, col) in enumerate(cap.meta["gaussians"]):
        b = boxes[k]
        mu = (pts.double().numpy() - b.center) @ b.rotation / b.half_extents
        means.append(torch.atanh(torch.tensor(mu).clamp(-0.999, 0.999)).float())
        scales.append(
            torch.log(sigma / torch.tensor(b.half_extents, dtype=torch.float32)).expand(len(pts), 3)
        )
        sh0.append(((col - 0.5) / 0.28209479177387814).unsqueeze(1))
        pids.append(torch.full((len(pts),), k))
    n = sum(len(x) for x in means)
    g = m.gaussians
    g["means"] = torch.nn.Parameter(torch.cat(means))
    g["scales"] = torch.nn.Parameter(torch.cat(scales).contiguous())
    g["quats"] = torch.nn.Parameter(torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1))
    g["opacities"] = torch.nn.Parameter(torch.full((n,), 3.0))
    g["sh0"] = torch.nn.Parameter(torch.cat(sh0))
    g["shN"] = torch.nn.Parameter(torch.zeros(n, 0, 3))
    g["part_ids"] = torch.cat(pids)
    return m


def test_candidates_include_identity_slides_and_edge_hinges():
    c, R, h = torch.zeros(3), torch.eye(3), torch.tensor([0.1, 0.2, 0.3])
    cands = candidate_motions(c, R, h)
    assert len(cands) == 1 + 6 * 8 + 2 * 8 + 3 * 4 * 3 * 2 * 10  # x is thin: long slides too
    for Rc, _t in cands:
        assert torch.allclose(Rc @ Rc.T, torch.eye(3, dtype=Rc.dtype), atol=1e-9)
    # a hinge about +z through the edge (0.1, 0.2, *) leaves that edge in place
    p = torch.tensor([0.1, 0.2, 0.0], dtype=torch.float64)
    hinges = [
        (Rc, t)
        for Rc, t in cands
        if not torch.allclose(Rc, torch.eye(3, dtype=Rc.dtype))
        and torch.allclose(Rc @ p + t, p)
        and abs(float(Rc[2, 2]) - 1) < 1e-9
    ]
    assert len(hinges) == 20  # +-z, 10 angles


def test_search_finds_the_drawer_slide():
    travel = 0.2  # = the drawer's full depth, one of the candidates
    cap, boxes = drawer_capture(n_views=8, size=32, travel=travel, n_gauss=1500)
    m = _model_from_scene(cap, boxes)
    other = prepare_state(cap, 1, None, "cpu")

    def render(model, state, vm, Ks, W, H):
        c, a, _ = render_rgb(model, state, vm, Ks, W, H, 0, torch.zeros(3))
        return c, a

    report = search_motions(m, other, render, n_views=4)
    R1, t1 = m.motion()
    assert report[0]["score"] < report[0]["score_before"]
    # the slide candidate wins; its short refinement may move it slightly (about a degree)
    assert report[0]["candidate"] in (1 + 6, 1 + 7)  # +x by 7/8 or 8/8 of the depth, refined below
    assert torch.allclose(R1[1], torch.eye(3), atol=0.03)
    assert torch.allclose(t1[1], torch.tensor([travel, 0.0, 0.0]), atol=0.015)
    # the photometric evidence per joint type: the slide beats every hinge before refinement
    kinds = report[0]["best_score_per_kind"]
    assert report[0]["chosen_kind"] == "prismatic"
    assert kinds["prismatic"] < kinds["revolute"] <= report[0]["score_before"]


# ---------------------------------------------------------------- parts may not interpenetrate
def _box(center, half, angle_deg=0.0):
    from structuregs.model.types import OrientedBox

    a = math.radians(angle_deg)
    Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    return OrientedBox(np.asarray(center, float), Rz, np.asarray(half, float))


class _Views:
    """The other state's views as search_motions reads them (photos all background)."""

    def __init__(self, n=2, size=4):
        self.viewmats = torch.eye(4).repeat(n, 1, 1)
        self.Ks = torch.eye(3).repeat(n, 1, 1)
        self.images = torch.zeros(n, size, size, 3)
        self.masks = torch.zeros(n, size, size)
        self.width = self.height = size

    def __len__(self):
        return len(self.viewmats)


def _door_scene():
    """A base cube (half 0.3) and a thin door (0.04 x 0.6 x 0.5) fitted open by 90 degrees about
    the base's front edge x = 0.3, y = 0.3: its closed place is flush against the face x = 0.3."""
    base = _box([0.0, 0.0, 0.0], [0.3, 0.3, 0.3])
    door = _box([0.6, 0.32, 0.0], [0.02, 0.3, 0.25], 90.0)
    gen = torch.Generator().manual_seed(0)
    return PartModel.from_boxes([base, door], 400, 0, generator=gen)


def test_inside_share_tells_a_door_turned_into_the_base_from_one_closed_on_it():
    from structuregs.model.rotations import axis_angle_matrix
    from structuregs.train.motion_search import allowed_depth, inside_share

    m = _door_scene()
    _, axes, h = (x[1].detach() for x in m.boxes(0))
    p = torch.tensor([0.3, 0.3, 0.0], dtype=torch.float64)
    shares = {}
    for ang in (-90.0, -135.0):  # closed flush; turned 45 degrees on, into the base
        R = axis_angle_matrix(torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64), math.radians(ang))
        m.set_motion(1, R.numpy(), (p - R @ p).numpy())
        depth = allowed_depth(h, axes, R, p - R @ p)
        assert depth == pytest.approx(0.04)  # a turn: as deep as the door is thin
        shares[ang] = inside_share(m, 1, 1, depth)
    assert inside_share(m, 1, 0, 0.04) == 0.0  # fitted open, outside the base
    assert shares[-90.0] == 0.0 and shares[-135.0] > 0.3

    # a drawer (0.2 long along x) pushed into its slot, flush with the face x = 0.3: allowed as
    # deep as it is long along the slide, so none of it counts; a turn would allow only 0.1
    drawer = _box([0.5, 0.0, 0.0], [0.1, 0.15, 0.05])
    dm = PartModel.from_boxes([_box([0, 0, 0], [0.3, 0.3, 0.3]), drawer], 400, 0)
    t = torch.tensor([-0.3, 0.0, 0.0], dtype=torch.float64)
    dm.set_motion(1, np.eye(3), t.numpy())
    _, d_axes, d_h = (x[1].detach() for x in dm.boxes(0))
    slide = allowed_depth(d_h, d_axes, torch.eye(3, dtype=torch.float64), t)
    assert slide == pytest.approx(0.2)
    assert inside_share(dm, 1, 1, slide) == 0.0 and inside_share(dm, 1, 1, 0.1) > 0.3


def test_search_rejects_a_turn_that_puts_the_door_inside_the_base():
    """Renders that favour the door deep inside the base (as semi-transparent early renders
    can, where a part stacked inside another adds alpha): the search keeps a motion that leaves
    it outside, unless the check is off."""
    from structuregs.train.motion_search import inside_share

    target = torch.tensor([0.05, 0.0, 0.0])  # inside the base

    def render(model, state, vm, Ks, W, H):
        d = (model.boxes(state)[0][1] - target).norm()
        alpha = (d / (1 + d)).expand(len(vm), H, W, 1)
        return torch.zeros(len(vm), H, W, 3), alpha

    chosen = {}
    for max_inside in (None, 0.1):
        m = _door_scene()
        rep = search_motions(m, _Views(), render, refine_steps=3, max_inside=max_inside)[0]
        chosen[max_inside] = (inside_share(m, 1, 1, 0.04), rep)
    assert chosen[None][0] > 0.3  # the renders alone take it into the base
    share, rep = chosen[0.1]
    assert share <= 0.1 and rep["inside"] <= 0.1 and rep["inside_over_limit"] > 0
    assert rep["candidate"] >= 0 and rep["chosen_kind"] == "revolute"


def test_coverage_saturates_so_stacking_alpha_does_not_pay():
    from structuregs.train.motion_search import silhouette_error

    masks = torch.zeros(1, 2, 2)
    masks[0, 0] = 1.0  # the top row is the object
    one = torch.tensor([[[0.4, 0.4], [0.1, 0.1]]])  # one semi-transparent layer
    two = torch.tensor([[[0.8, 0.8], [0.1, 0.1]]])  # two stacked
    assert silhouette_error(two, masks, 1.0) < silhouette_error(one, masks, 1.0)
    assert silhouette_error(two, masks, 0.3) == pytest.approx(silhouette_error(one, masks, 0.3))
    bare = torch.tensor([[[0.1, 0.1], [0.1, 0.1]]])  # the object left uncovered
    assert silhouette_error(bare, masks, 0.3) > silhouette_error(one, masks, 0.3)
    # at 1 it is the plain L1 of alpha against the masks
    assert silhouette_error(one, masks, 1.0) == pytest.approx(float((one - masks).abs().mean()))
