"""The automatic masks' reliability check: each mask against its hull silhouette, one way at a
time (structuregs.sfm.masks, module doc step 4)."""

import numpy as np


def _disc(cx, cy, r, shape=(120, 160)):
    y, x = np.mgrid[: shape[0], : shape[1]]
    return (x - cx) ** 2 + (y - cy) ** 2 <= r**2


def test_right_masks_inside_a_loose_hull_are_reliable_and_outliers_are_not():
    from structuregs.sfm.masks import HullAgreement, disagreeing, iou

    hull = _disc(80, 60, 40)
    # right masks: the object fills 75-92 % of a loose hull (a concave object, a coarse grid)
    agreement = {
        f"start/{k:04d}.jpg": HullAgreement.of(_disc(80, 60, r), hull)
        for k, r in enumerate([35, 36, 37, 38, 36, 35, 37, 38])
    }
    assert min(a.iou for a in agreement.values()) < 0.8  # an IoU bound would flag them
    assert disagreeing(agreement) == []
    # one mask took in the floor beside the object
    floor = _disc(80, 60, 36) | _disc(130, 100, 18)
    agreement["start/0100.jpg"] = HullAgreement.of(floor, hull)
    # one mask lost half the object (an open drawer missed)
    half = _disc(80, 60, 37) & (np.mgrid[:120, :160][1] < 80)
    agreement["start/0101.jpg"] = HullAgreement.of(half, hull)
    got = agreement["start/0100.jpg"]
    assert got.outside > 0.05 and abs(got.iou - iou(floor, hull)) < 1e-12
    assert agreement["start/0101.jpg"].short > 0.5
    assert disagreeing(agreement) == ["start/0100.jpg", "start/0101.jpg"]


def test_an_empty_mask_is_unreliable():
    from structuregs.sfm.masks import HullAgreement, disagreeing

    hull = _disc(80, 60, 40)
    agreement = {f"end/{k:04d}.jpg": HullAgreement.of(_disc(80, 60, 37), hull) for k in range(5)}
    agreement["end/0009.jpg"] = a = HullAgreement.of(np.zeros_like(hull), hull)
    assert a.outside == 0.0 and a.short == 1.0 and a.iou == 0.0
    assert disagreeing(agreement) == ["end/0009.jpg"]
