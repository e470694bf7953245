"""`structuregs render`: a two-state capture of an articulated asset, rendered with MuJoCo."""

from __future__ import annotations

from pathlib import Path

import typer

from structuregs.errors import AssetError


def parse_joint_values(items: list[str]) -> tuple[tuple[str, float | None, float], ...]:
    """``NAME=END`` or ``NAME=START:END`` (asset units: radians / meters) -> (name, start, end)."""
    out: list[tuple[str, float | None, float]] = []
    for item in items:
        if "=" not in item:
            raise AssetError(f"--joint {item!r}: expected NAME=END or NAME=START:END")
        name, val = item.split("=", 1)
        try:
            if ":" in val:
                s, e = val.split(":", 1)
                out.append((name.strip(), float(s), float(e)))
            else:
                out.append((name.strip(), None, float(val)))
        except ValueError as err:
            raise AssetError(f"--joint {item!r}: values must be numbers ({err})") from err
    return tuple(out)


def render(
    asset: str = typer.Argument(
        ...,
        help="URDF or MJCF file, an asset folder, or builtin:NAME (cabinet4, drawer, "
        "kitchen_unit, laptop, lid_box, two_door)",
    ),
    out: Path = typer.Option(..., "--out", "-o", help="output capture folder"),
    views: int = typer.Option(100, help="views per state (PARIS protocol: 100)"),
    sparse: bool = typer.Option(
        False, "--sparse", help="sparse setting: 10 views per state (overrides --views)"
    ),
    width: int = typer.Option(800, help="image width in pixels"),
    height: int = typer.Option(800, help="image height in pixels"),
    fx: float | None = typer.Option(
        None, help="focal length x in pixels", show_default="1111.1 * width / 800"
    ),
    fy: float | None = typer.Option(None, help="focal length y in pixels", show_default="fx"),
    radius: float = typer.Option(3.0, help="camera distance in bounding radii of the object"),
    seed: int = typer.Option(0, help="seed of the camera draws (end state uses seed + 1)"),
    same_cameras: bool = typer.Option(False, "--same-cameras", help="same cameras for both states"),
    cameras: Path | None = typer.Option(
        None, help="camera file: PARIS camera_<split>.json or our cameras.json (both states)"
    ),
    end_fraction: float = typer.Option(
        0.5, help="end value of each movable joint as a fraction of its range"
    ),
    joint: list[str] = typer.Option(
        [], "--joint", help="NAME=END or NAME=START:END in radians/meters; repeat per joint"
    ),
    beyond_limits: bool = typer.Option(
        False,
        "--beyond-limits",
        help="accept --joint values outside the joint's limits (refused by default)",
    ),
    depth: bool = typer.Option(
        False, "--depth", help="also write depth/NNNN.npy (z-depth, meters)"
    ),
    scene: str = typer.Option(
        "none",
        help="none: the object alone on black; room: standing in a "
        "textured room, hand-held camera walks, JPEG photos in OUT/photos "
        "(a test bed for `structuregs sfm` / `run PHOTOS`); wall: the same room with "
        "the object's back against a wall (built-in furniture, e.g. builtin:kitchen_unit), "
        "photos from the front half-space (+-70 deg) only; desk: a table-top object (e.g. "
        "builtin:small_box) on a wood desk in a room of real size, photographed close",
    ),
    marker: str | None = typer.Option(
        None,
        help="room scene: ArUco marker DICT:MARKER_ID:SIZE_M on "
        "the floor at the world origin, e.g. DICT_4X4_50:0:0.15",
    ),
    effects: str = typer.Option(
        "",
        help="room scene: what a phone does to the photos: phone (all at level 1), "
        "phone=LEVEL, or a list of exposure, vignette, noise, blur, jpeg, lens, floor, "
        "clutter (things around the object), hand (the user's hand on the moving part in "
        "some photos), light (a lamp with shadows, other in each state) (NAME or NAME=LEVEL), "
        "e.g. exposure,lens=0.5 or phone,floor=0,hand=0",
    ),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace OUT if it exists"),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bar"),
) -> None:
    """Render a two-state capture (RGBA images, cameras, gt.json, GT meshes) of an articulated asset."""
    from structuregs.capture.render import RenderConfig, render_capture

    cfg = RenderConfig(
        views=10 if sparse else views,
        width=width,
        height=height,
        fx=fx,
        fy=fy,
        radius=radius,
        seed=seed,
        same_cameras=same_cameras,
        cameras_file=str(cameras) if cameras else None,
        end_fraction=end_fraction,
        joint_values=parse_joint_values(joint),
        beyond_limits=beyond_limits,
        depth=depth,
        scene=scene,
        marker=marker,
        effects=effects,
        progress=not quiet,
    )
    path = render_capture(asset, out, cfg, overwrite=overwrite)
    typer.echo(f"wrote {path}")
