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
