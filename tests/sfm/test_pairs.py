"""Matching pairs beyond the exhaustive size: neighbours within a state, and cross-state pairs."""

from structuregs.sfm.reconstruct import _pairs


def test_sequential_and_cross_state_pairs():
    names = [f"start/{i:03d}.jpg" for i in range(60)] + [f"end/{i:03d}.jpg" for i in range(60)]
    pairs = _pairs(names, overlap=8, cross_stride=3)
    assert len(set(pairs)) == len(pairs)
    within = [(a, b) for a, b in pairs if a.split("/")[0] == b.split("/")[0]]
    cross = [(a, b) for a, b in pairs if a.split("/")[0] != b.split("/")[0]]
    # each photo meets its 8 successors in its own walk, and the walk's loop is closed
    assert ("start/000.jpg", "start/008.jpg") in within and (
        "start/000.jpg",
        "start/009.jpg",
    ) not in within
    assert ("start/000.jpg", "start/059.jpg") in within
    # every third photo of each state meets every photo of the other
    assert ("start/003.jpg", "end/041.jpg") in cross and ("start/041.jpg", "end/003.jpg") in cross
    assert ("start/001.jpg", "end/001.jpg") not in cross
    linear = len(pairs)
    assert linear < 0.45 * (120 * 119 // 2)  # far below exhaustive matching
    # every photo takes part in cross-state pairs (the two sessions are tied everywhere)
    touched = {a for a, _ in cross} | {b for _, b in cross}
    assert touched == set(names)
