"""Capture -> training tensors, with the input checks that make ``fit`` fail early and clearly."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from structuregs.capture.types import STATE_NAMES, Capture
from structuregs.errors import FitError


@dataclass
class StateData:
    """All views of one state, resized to a common size.

    images [V, H, W, 3] float in [0, 1]; masks [V, H, W] float in [0, 1] (area-resampled);
    viewmats [V, 4, 4]; Ks [V, 3, 3] (scaled to the training size).
    """

    name: str
    images: torch.Tensor
    masks: torch.Tensor
    viewmats: torch.Tensor
    Ks: torch.Tensor
    width: int
    height: int
    struct_masks: torch.Tensor | None = None  # [V, h, w] masks at the structure-image size
    struct_Ks: torch.Tensor | None = None  # [V, 3, 3]
    struct_width: int = 0
    struct_height: int = 0
    view_names: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.images.shape[0])


def validate_capture(capture: Capture) -> None:
    """Raise FitError for captures that cannot be fitted (before any output is written)."""
    where = f" ({capture.root})" if capture.root else ""
    if len(capture.states) != 2:
        raise FitError(
            f"a capture needs two states {STATE_NAMES}, got {len(capture.states)}{where}"
        )
    for i, st in enumerate(capture.states):
        label = f"state {i} ({st.name or STATE_NAMES[i]!r})"
        if len(st.views) == 0:
            raise FitError(
                f"{label} has no views{where}: a fit needs images of both the start and the end state"
            )
        sizes = {(v.width, v.height) for v in st.views}
        if len(sizes) > 1:
            detail = ", ".join(f"{v.name}: {v.width}x{v.height}" for v in st.views[:6])
            raise FitError(
                f"{label}: images differ in size ({detail}...){where}; resize them to one size per state"
            )
        for v in st.views:
            if v.mask.shape != (v.height, v.width):
                raise FitError(
                    f"{label} view {v.name!r}: mask {v.mask.shape} does not match image {v.rgb.shape[:2]}"
                )
            if (v.camera.width, v.camera.height) != (v.width, v.height):
                raise FitError(
                    f"{label} view {v.name!r}: camera is {v.camera.width}x{v.camera.height} but the image is "
                    f"{v.width}x{v.height}"
                )
            if not np.asarray(v.mask).any():
                raise FitError(
                    f"{label} view {v.name!r} has an empty object mask{where}: every view needs the object "
                    "segmented (check the masks folder)"
                )


def _resize(x: torch.Tensor, h: int, w: int) -> torch.Tensor:  # [V, C, H, W]
    if x.shape[-2:] == (h, w):
        return x
    return F.interpolate(x, size=(h, w), mode="area")


def _crop_windows(masks: list[np.ndarray], margin: float) -> tuple[int, list[tuple[int, int]]]:
    """One square window size S for all views and each view's top-left corner (x0, y0), centered
    on its mask's bounding box and large enough for every view's box plus ``margin``."""
    boxes = []
    for m in masks:
        ys, xs = np.nonzero(m)
        boxes.append((xs.min(), xs.max() + 1, ys.min(), ys.max() + 1))
    side = max(max(x1 - x0, y1 - y0) for x0, x1, y0, y1 in boxes)
    S = int(np.ceil(side * (1 + 2 * margin)))
    corners = [
        (int(round((x0 + x1 - S) / 2)), int(round((y0 + y1 - S) / 2))) for x0, x1, y0, y1 in boxes
    ]
    return S, corners


def _crop(a: np.ndarray, x0: int, y0: int, S: int) -> np.ndarray:
    """Window [y0:y0+S, x0:x0+S] of ``a`` ([H, W, ...]), zero-padded where it leaves the image."""
    out = np.zeros((S, S) + a.shape[2:], dtype=a.dtype)
    H, W = a.shape[:2]
    sx0, sy0, sx1, sy1 = max(x0, 0), max(y0, 0), min(x0 + S, W), min(y0 + S, H)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0 - y0 : sy1 - y0, sx0 - x0 : sx1 - x0] = a[sy0:sy1, sx0:sx1]
    return out


def prepare_state(
    capture: Capture,
    state: int,
    image_size: int | None,
    device: torch.device | str,
    background: tuple[float, float, float] = (0.0, 0.0, 0.0),
    crop_margin: float | None = None,
    structure_downscale: int = 1,
) -> StateData:
    """Stack one state's views; ground truth is composited on ``background`` with its mask.

    crop_margin: if set, every view is cropped to a square window around its object mask (the
    same size for all views of the state, ``crop_margin`` x the largest mask box added on each
    side, zero-padded at image borders) before resizing, and its K is shifted to match: small
    training images then spend their pixels on the object. structure_downscale: the structure
    images (and their masks) use an image this many times smaller.
    """
    st = capture.states[state]
    rgbs = [v.rgb for v in st.views]
    masks = [np.asarray(v.mask, bool) for v in st.views]
    Ks_np = np.stack([v.camera.K for v in st.views]).astype(np.float64)
    if crop_margin is not None:
        S, corners = _crop_windows(masks, crop_margin)
        rgbs = [_crop(a, x0, y0, S) for a, (x0, y0) in zip(rgbs, corners)]
        masks = [_crop(m, x0, y0, S) for m, (x0, y0) in zip(masks, corners)]
        for K, (x0, y0) in zip(Ks_np, corners):
            K[0, 2] -= x0
            K[1, 2] -= y0
    H0, W0 = masks[0].shape
    if image_size is None or image_size >= max(W0, H0):
        W, H = W0, H0
    else:
        f = image_size / max(W0, H0)
        W, H = max(1, int(round(W0 * f))), max(1, int(round(H0 * f)))
    rgb = torch.from_numpy(np.stack(rgbs)).float().div(255.0)  # [V, H0, W0, 3]
    mask = torch.from_numpy(np.stack(masks)).float()
    # premultiply before resampling so the capture's own background never leaks into borders
    rgb = _resize((rgb * mask.unsqueeze(-1)).permute(0, 3, 1, 2), H, W).permute(0, 2, 3, 1)
    mask = _resize(mask.unsqueeze(1), H, W).squeeze(1).clamp(0, 1)
    bg = torch.tensor(background, dtype=torch.float32)
    img = rgb + bg * (1 - mask.unsqueeze(-1))
    Ks = torch.from_numpy(Ks_np).float()
    Ks[:, 0, :] *= W / W0
    Ks[:, 1, :] *= H / H0
    viewmats = torch.from_numpy(np.stack([v.camera.viewmat for v in st.views])).float()
    # structure images only guide the boxes: they may use a coarser grid (cost ~ pixels)
    sw, sh = max(1, W // structure_downscale), max(1, H // structure_downscale)
    sKs = Ks.clone()
    sKs[:, 0, :] *= sw / W
    sKs[:, 1, :] *= sh / H
    smask = _resize(mask.unsqueeze(1), sh, sw).squeeze(1).clamp(0, 1)
    return StateData(
        name=st.name or STATE_NAMES[state],
        images=img.contiguous().to(device),
        masks=mask.contiguous().to(device),
        viewmats=viewmats.to(device),
        Ks=Ks.to(device),
        width=W,
        height=H,
        struct_masks=smask.contiguous().to(device),
        struct_Ks=sKs.to(device),
        struct_width=sw,
        struct_height=sh,
        view_names=tuple(v.name for v in st.views),
    )


def scene_scale(capture: Capture) -> float:
    """3DGS 'cameras extent': 1.1 x the largest distance of a camera center from their mean."""
    centers = np.array([v.camera.center for st in capture.states for v in st.views])
    return float(1.1 * np.linalg.norm(centers - centers.mean(0), axis=1).max()) or 1.0
