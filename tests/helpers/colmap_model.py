"""A small COLMAP model writer for tests (text and binary, per COLMAP's documented formats), and
``capture_to_colmap``: a rendered capture (with depth maps) as a COLMAP capture folder, with
points3D sampled from the depth maps and tracks naming every image that sees each point."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from structuregs.capture.io import save_rgba
from structuregs.capture.types import STATE_NAMES, Capture
from structuregs.geometry import look_at, matrix_to_quat
from structuregs.model.visual_hull import backproject_depth

MODEL_IDS = {
    "SIMPLE_PINHOLE": 0,
    "PINHOLE": 1,
    "SIMPLE_RADIAL": 2,
    "RADIAL": 3,
    "OPENCV": 4,
    "FULL_OPENCV": 6,
}


def write_model(sparse: Path, cameras: dict, images: dict, points: dict, binary: bool) -> None:
    """cameras {id: (model, w, h, params)}; images {id: (qvec, tvec, camera_id, name, [(x, y, point3D_id)])};
    points {id: (xyz, rgb, error, [(image_id, point2D_idx)])}."""
    sparse.mkdir(parents=True, exist_ok=True)
    if binary:
        with open(sparse / "cameras.bin", "wb") as f:
            f.write(struct.pack("<Q", len(cameras)))
            for cid, (model, w, h, params) in cameras.items():
                f.write(struct.pack("<iiQQ", cid, MODEL_IDS[model], w, h))
                f.write(struct.pack("<" + "d" * len(params), *params))
        with open(sparse / "images.bin", "wb") as f:
            f.write(struct.pack("<Q", len(images)))
            for iid, (q, t, cid, name, p2d) in images.items():
                f.write(struct.pack("<idddddddi", iid, *q, *t, cid))
                f.write(name.encode() + b"\x00")
                f.write(struct.pack("<Q", len(p2d)))
                for x, y, pid in p2d:
                    f.write(struct.pack("<ddq", x, y, pid))
        with open(sparse / "points3D.bin", "wb") as f:
            f.write(struct.pack("<Q", len(points)))
            for pid, (xyz, rgb, err, track) in points.items():
                f.write(struct.pack("<QdddBBBd", pid, *xyz, *(int(c) for c in rgb), err))
                f.write(struct.pack("<Q", len(track)))
                for iid, idx in track:
                    f.write(struct.pack("<ii", iid, idx))
        return
    with open(sparse / "cameras.txt", "w") as f:
        f.write(
            "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        )
        for cid, (model, w, h, params) in cameras.items():
            f.write(
                " ".join([str(cid), model, str(w), str(h)] + [repr(float(p)) for p in params])
                + "\n"
            )
    with open(sparse / "images.txt", "w") as f:
        f.write("# Image list with two lines of data per image:\n")
        f.write(
            "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
        )
        for iid, (q, t, cid, name, p2d) in images.items():
            f.write(
                " ".join([str(iid)] + [repr(float(v)) for v in (*q, *t)] + [str(cid), name]) + "\n"
            )
            f.write(" ".join(f"{x!r} {y!r} {pid}" for x, y, pid in p2d) + "\n")
    with open(sparse / "points3D.txt", "w") as f:
        f.write("# 3D point list with one line of data per point:\n")
        f.write("#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n")
        for pid, (xyz, rgb, err, track) in points.items():
            f.write(
                " ".join(
                    [str(pid)]
                    + [repr(float(v)) for v in xyz]
                    + [str(int(c)) for c in rgb]
                    + [repr(err)]
                    + [f"{i} {j}" for i, j in track]
                )
                + "\n"
            )


def look_at_rig(n: int, polar_deg: float, radius: float) -> list[np.ndarray]:
    """n world-to-camera 4x4s (OpenCV, no roll) on a ring at ``polar_deg`` from +z, looking at the origin."""
    out = []
    for i in range(n):
        az, pol = 2 * np.pi * i / n, np.radians(polar_deg)
        eye = radius * np.array([np.sin(pol) * np.cos(az), np.sin(pol) * np.sin(az), np.cos(pol)])
        out.append(look_at(eye, np.zeros(3)))
    return out


def similarity(scale: float = 1.0, R=None, t=None) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = scale * (np.eye(3) if R is None else np.asarray(R))
    T[:3, 3] = 0.0 if t is None else t
    return T


def capture_to_colmap(
    cap: Capture,
    out: Path,
    binary: bool = False,
    n_points: int = 2000,
    seed: int = 0,
    to_colmap: np.ndarray | None = None,
    masks_as_files: bool = False,
    depth_tol: float = 0.01,
    noise: float = 0.0,
) -> dict:
    """Write ``cap`` (views with depth) as a COLMAP capture in ``out``; the COLMAP world is
    ``to_colmap @ x`` (a 4x4 similarity, default identity). Returns what was written:
    {"image_ids": {(state, view index): id}, "points": [N, 3] in cap's world, "tracks": list of
    image-id lists, "point_states": [N, 2] bool (seen by a state)}."""
    out = Path(out)
    T = np.eye(4) if to_colmap is None else np.asarray(to_colmap, dtype=np.float64)
    a = np.cbrt(np.linalg.det(T[:3, :3]))
    Q, b = T[:3, :3] / a, T[:3, 3]
    rng = np.random.default_rng(seed)
    cameras, images, image_ids = {}, {}, {}
    views = [(s, i, v) for s, st in enumerate(cap.states) for i, v in enumerate(st.views)]
    for k, (s, i, v) in enumerate(views, start=1):
        name = f"{STATE_NAMES[s]}/{i:04d}.png"
        (out / "images" / STATE_NAMES[s]).mkdir(parents=True, exist_ok=True)
        if masks_as_files:
            from PIL import Image

            Image.fromarray(v.rgb).save(out / "images" / name)
            (out / "masks" / STATE_NAMES[s]).mkdir(parents=True, exist_ok=True)
            Image.fromarray(v.mask.astype(np.uint8) * 255).save(out / "masks" / name)
        else:
            save_rgba(out / "images" / name, v.rgb, v.mask)
        K = v.camera.K
        cameras[k] = ("PINHOLE", v.width, v.height, [K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
        R, t = v.camera.viewmat[:3, :3], v.camera.viewmat[:3, 3]
        Rc, tc = R @ Q.T, a * t - R @ Q.T @ b
        images[k] = [matrix_to_quat(Rc), tc, k, name, []]
        image_ids[(s, i)] = k
    # points: depth samples of every view, subsampled per state
    pts, cols = [], []
    for st in cap.states:
        p, c = zip(*(backproject_depth(v, with_colors=True) for v in st.views))
        p, c = np.concatenate(p), np.concatenate(c)
        sel = rng.choice(len(p), size=min(n_points, len(p)), replace=False)
        pts.append(p[sel])
        cols.append(c[sel])
    pts = np.concatenate(pts)
    if noise:
        pts = pts + rng.normal(0.0, noise, size=pts.shape)
    cols = np.concatenate(cols)
    tracks = [[] for _ in range(len(pts))]
    for s, i, v in views:
        pix, z = v.camera.project(pts)
        u, vv = np.floor(pix[:, 0]).astype(int), np.floor(pix[:, 1]).astype(int)
        ok = (z > 0) & (u >= 0) & (u < v.width) & (vv >= 0) & (vv < v.height)
        idx = np.nonzero(ok)[0]
        d = v.depth[vv[idx], u[idx]]
        seen = idx[(d > 0) & (np.abs(d - z[idx]) < depth_tol) & v.mask[vv[idx], u[idx]]]
        k = image_ids[(s, i)]
        for j in seen:
            tracks[j].append((k, len(images[k][4])))
            images[k][4].append((float(pix[j, 0]), float(pix[j, 1]), int(j) + 1))
    points = {}
    pts_c = pts @ T[:3, :3].T + b
    keep = [j for j in range(len(pts)) if tracks[j]]
    for j in keep:
        points[j + 1] = (pts_c[j], np.round(cols[j] * 255).astype(np.uint8), 0.5, tracks[j])
    write_model(
        out / "sparse" / "0", cameras, {k: tuple(v) for k, v in images.items()}, points, binary
    )
    state_of = {k: s for (s, _), k in image_ids.items()}
    point_states = np.array(
        [[any(state_of[k] == s for k, _ in tracks[j]) for s in (0, 1)] for j in keep]
    )
    return {
        "image_ids": image_ids,
        "points": pts[keep],
        "colors": np.round(cols[keep] * 255).astype(np.uint8),
        "tracks": [tracks[j] for j in keep],
        "point_states": point_states.reshape(-1, 2),
    }
