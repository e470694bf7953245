"""Photo ids in the SfM database follow the photo names, whatever order the extractor's threads
wrote them in: the ids order the matching and break the mapper's ties."""

import sqlite3

import numpy as np


def _photos(root, names):
    from PIL import Image

    rng = np.random.default_rng(0)
    for n in names:
        (root / n).parent.mkdir(parents=True, exist_ok=True)
        img = rng.integers(0, 255, (30, 40, 3)).astype(np.uint8)
        Image.fromarray(img).resize((200, 150), Image.Resampling.BICUBIC).save(root / n)


def _by_id(db):
    con = sqlite3.connect(db)
    try:
        names = dict(con.execute("SELECT image_id, name FROM images"))
        kp = dict(con.execute("SELECT image_id, rows FROM keypoints"))
        frames = sorted(con.execute("SELECT frame_id, data_id FROM frame_data"))
        prior = dict(con.execute("SELECT corr_data_id, position FROM pose_priors"))
    finally:
        con.close()
    return names, kp, frames, prior


def test_ids_are_renumbered_in_name_order_with_their_features_and_priors(tmp_path):
    from structuregs.sfm.reconstruct import _number_by_name, load_pycolmap

    load_pycolmap()
    import pycolmap

    names = [f"{s}/{i:04d}.jpg" for s in ("start", "end") for i in range(3)]
    _photos(tmp_path / "photos", names)
    db = tmp_path / "database.db"
    pycolmap.extract_features(
        db, tmp_path / "photos", image_names=names, device=pycolmap.Device.cpu
    )
    # shuffle the ids as a race between the threads would, and give one photo a GPS prior
    con = sqlite3.connect(db)
    with con:
        perm = {1: 4, 2: 6, 3: 1, 4: 5, 5: 2, 6: 3}
        for table, col in [
            ("images", "image_id"),
            ("keypoints", "image_id"),
            ("descriptors", "image_id"),
            ("frames", "frame_id"),
            ("frame_data", "frame_id"),
            ("frame_data", "data_id"),
        ]:
            con.execute(f"UPDATE {table} SET {col} = {col} + 100")
            for a, b in perm.items():
                con.execute(f"UPDATE {table} SET {col} = ? WHERE {col} = ?", (b, a + 100))
        gps_of = dict(con.execute("SELECT image_id, name FROM images"))[3]
        con.execute(
            "INSERT INTO pose_priors VALUES (1, 3, 1, 0, ?, NULL, NULL, 0)",
            (np.array([1.0, 2.0, 3.0]).tobytes(),),
        )
    con.close()
    before_names, before_kp, _, _ = _by_id(db)
    kp_of = {before_names[i]: r for i, r in before_kp.items()}
    assert [before_names[i] for i in sorted(before_names)] != sorted(names)

    _number_by_name(db)

    after_names, after_kp, frames, prior = _by_id(db)
    assert [after_names[i] for i in sorted(after_names)] == sorted(names)
    assert {after_names[i]: r for i, r in after_kp.items()} == kp_of
    assert frames == [(i, i) for i in range(1, 7)]
    assert [after_names[i] for i in prior] == [gps_of]
    # COLMAP reads the renumbered database
    with pycolmap.Database.open(db) as d:
        assert sorted(im.name for im in d.read_all_images()) == sorted(names)
        assert all(d.num_keypoints_for_image(i) == after_kp[i] for i in after_kp)
