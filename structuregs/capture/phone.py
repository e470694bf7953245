"""What a phone does to the room test bed's photos (``structuregs render --scene room --effects``).

Each effect has a level (1 = a typical phone, 0 = off; levels above 1 are harsher) and is
drawn from the render seed, so the same settings give the same photos:

- ``exposure``: per-photo auto exposure, a gain of x0.6 to x1.6 (log-uniform) at level 1, and a
  white balance of a few % per channel (red and blue against green, sd 4 %);
- ``vignette``: a radial fall-off of the light, 30 % at the corners at level 1;
- ``noise``: sensor noise, shot (Poisson, 1000 electrons at full scale at level 1) and read
  (Gaussian, sd 0.3 % of full scale);
- ``blur``: motion blur on a quarter of the photos, a straight stroke of 0.6-1.5 % of the
  image width at a random angle;
- ``jpeg``: JPEG quality drawn per photo, 75-90 at level 1;
- ``lens``: the barrel distortion of a wide lens, one k1 per capture, -0.05 to -0.12 at level 1
  (OpenCV's radial model, k2 = p1 = p2 = 0): the pinhole render is distorted with ``cv2.remap``;
  the capture's cameras stay the undistorted pinhole and ``capture.json`` records k1;
- ``floor``: a plainer floor, a low-contrast rug with few marks instead of the confetti one;
- ``clutter``: static things on the floor around the object, in both states, and ``hand``: the
  user's forearm and hand holding the moving part in some photos, and ``light``: a lamp that
  casts shadows and differs between the two states (``structuregs.capture.clutter``).

``phone`` switches all of them on; ``phone=0.5`` all at half level; ``exposure,noise=2`` two of
them. Exposure, white balance, vignetting, noise and blur are applied in linear light before
the lens, so the capture's own images (pinhole, true masks) carry them too; the photos then get
the lens and the JPEG.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from structuregs.errors import CaptureError

EFFECTS = (
    "exposure",
    "vignette",
    "noise",
    "blur",
    "jpeg",
    "lens",
    "floor",
    "clutter",
    "hand",
    "light",
)
PRESET = "phone"
GAMMA = 2.2  # sRGB <-> linear light, close enough for a test bed


@dataclass(frozen=True)
class PhoneEffects:
    """Effect name -> level (only the ones that are on)."""

    levels: tuple[tuple[str, float], ...] = ()

    @classmethod
    def parse(cls, text: str | None) -> PhoneEffects:
        """``phone``, ``phone=LEVEL`` or a comma list of ``NAME`` / ``NAME=LEVEL``; '' / none: off."""
        out: dict[str, float] = {}
        text = (text or "").strip()
        if text.lower() in ("", "none"):
            return cls()
        for item in text.split(","):
            name, _, lvl = item.strip().partition("=")
            name = name.strip().lower()
            try:
                level = float(lvl) if lvl.strip() else 1.0
            except ValueError as e:
                raise CaptureError(f"--effects {text!r}: level of {name!r} must be a number") from e
            if not (np.isfinite(level) and level >= 0):
                raise CaptureError(f"--effects {text!r}: level of {name!r} must be >= 0")
            if name == PRESET:
                out.update({e: level for e in EFFECTS})
            elif name in EFFECTS:
                out[name] = level
            else:
                raise CaptureError(
                    f"--effects {text!r}: unknown effect {name!r}; choose {PRESET} or any of "
                    f"{', '.join(EFFECTS)} (NAME=LEVEL, 1 = a typical phone)"
                )
        return cls(tuple((e, out[e]) for e in EFFECTS if out.get(e, 0.0) > 0))

    def level(self, name: str) -> float:
        return dict(self.levels).get(name, 0.0)

    def __bool__(self) -> bool:
        return bool(self.levels)

    def __str__(self) -> str:
        return ",".join(f"{n}={v:g}" for n, v in self.levels)


@dataclass(frozen=True)
class PhotoDraw:
    """One photo's draw of the effects (all neutral when an effect is off)."""

    gain: tuple[float, float, float] = (1.0, 1.0, 1.0)  # exposure x white balance, per channel
    vignette: float = 0.0  # fall-off at the image corners (share of the light lost)
    shot_electrons: float = 0.0  # electrons at full scale (0: no shot noise)
    read_sd: float = 0.0  # read noise sd, share of full scale
    blur_px: float = 0.0  # motion-blur stroke length (pixels)
    blur_angle_deg: float = 0.0
    jpeg_quality: int | None = None  # None: the render's --jpeg-quality

    def to_dict(self) -> dict:
        return {
            "gain": [round(g, 6) for g in self.gain],
            "blur_px": round(self.blur_px, 3),
            "blur_angle_deg": round(self.blur_angle_deg, 2),
            "jpeg_quality": self.jpeg_quality,
        }


def lens_k1(effects: PhoneEffects, seed: int) -> float:
    """The capture's barrel distortion k1 (0 without the lens effect): one lens per phone."""
    lvl = effects.level("lens")
    if lvl <= 0:
        return 0.0
    rng = np.random.default_rng([int(seed), 0x1E45])
    return float(-lvl * rng.uniform(0.05, 0.12))


def draw_photo(effects: PhoneEffects, seed: int, state: int, index: int, width: int) -> PhotoDraw:
    """The effects of photo ``index`` of state ``state``, from its own seeded generator."""
    rng = np.random.default_rng([int(seed), int(state), int(index), 0x9407])
    u = rng.random(8)  # fixed draws, so that switching one effect leaves the others as they were
    wb = rng.normal(0.0, 0.04, 2)
    gain = np.ones(3)
    lvl = effects.level("exposure")
    if lvl > 0:
        g = np.exp(lvl * (np.log(0.6) + u[0] * (np.log(1.6) - np.log(0.6))))
        gain = g * np.array([np.exp(lvl * wb[0]), 1.0, np.exp(lvl * wb[1])])
    kw: dict = {"gain": tuple(float(x) for x in gain)}
    if effects.level("vignette") > 0:
        kw["vignette"] = float(min(0.9, 0.3 * effects.level("vignette")))
    if effects.level("noise") > 0:
        kw["shot_electrons"] = 1000.0 / effects.level("noise")
        kw["read_sd"] = 0.003 * effects.level("noise")
    lvl = effects.level("blur")
    if lvl > 0 and u[1] < 0.25:
        kw["blur_px"] = float(lvl * width * (0.006 + 0.009 * u[2]))
        kw["blur_angle_deg"] = float(360.0 * u[3])
    lvl = effects.level("jpeg")
    if lvl > 0:
        kw["jpeg_quality"] = int(np.clip(round(100 - lvl * (10 + 15 * u[4])), 20, 100))
    return PhotoDraw(**kw)


def _motion_kernel(length: float, angle_deg: float) -> np.ndarray:
    """A normalised straight stroke of ``length`` pixels (supersampled, so fractions count)."""
    import cv2

    ss = 8
    size = int(np.ceil(length)) | 1
    big = np.zeros((size * ss, size * ss), np.float32)
    c = (size * ss - 1) / 2
    d = 0.5 * length * ss * np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))])
    p0 = (int(round(c - d[0])), int(round(c - d[1])))
    p1 = (int(round(c + d[0])), int(round(c + d[1])))
    cv2.line(big, p0, p1, 1.0, thickness=ss)
    k = cv2.resize(big, (size, size), interpolation=cv2.INTER_AREA)
    return k / k.sum()


def to_linear(rgb: np.ndarray) -> np.ndarray:
    return (rgb.astype(np.float32) / 255.0) ** GAMMA


def to_srgb(lin: np.ndarray) -> np.ndarray:
    return (np.clip(lin, 0.0, 1.0) ** (1.0 / GAMMA) * 255.0 + 0.5).astype(np.uint8)


def blur_and_expose(lin: np.ndarray, draw: PhotoDraw) -> np.ndarray:
    """What happens before the light reaches the lens' image: motion blur, then the exposure
    and white balance gains (linear light [H, W, 3] float32)."""
    import cv2

    if draw.blur_px >= 1.0:
        lin = cv2.filter2D(lin, -1, _motion_kernel(draw.blur_px, draw.blur_angle_deg))
    return lin * np.asarray(draw.gain, np.float32)[None, None, :]


def sensor(lin: np.ndarray, draw: PhotoDraw, noise_seed) -> np.ndarray:
    """Vignetting (about the image centre) and shot + read noise (seeded) on linear light."""
    if draw.vignette > 0:
        H, W = lin.shape[:2]
        y, x = np.mgrid[0:H, 0:W].astype(np.float32)
        r2 = ((x - (W - 1) / 2) ** 2 + (y - (H - 1) / 2) ** 2) / ((W / 2) ** 2 + (H / 2) ** 2)
        lin = lin * (1.0 - draw.vignette * r2)[..., None]
    if draw.shot_electrons > 0 or draw.read_sd > 0:
        rng = np.random.default_rng(noise_seed)
        lin = np.clip(lin, 0.0, 1.0)
        if draw.shot_electrons > 0:
            lin = rng.poisson(lin * draw.shot_electrons).astype(np.float32) / draw.shot_electrons
        if draw.read_sd > 0:
            lin = lin + rng.normal(0.0, draw.read_sd, lin.shape).astype(np.float32)
    return lin


def apply_photometric(rgb: np.ndarray, draw: PhotoDraw, noise_seed) -> np.ndarray:
    """Blur, exposure and white balance, vignetting and noise on an [H, W, 3] uint8 image, in
    linear light -> uint8 (no lens)."""
    return to_srgb(sensor(blur_and_expose(to_linear(rgb), draw), draw, noise_seed))


def lens_padding(K: np.ndarray, width: int, height: int, k1: float) -> tuple[int, int]:
    """Pixels to add on each side (x, y) of a pinhole render so that every pixel of the
    distorted photo (``k1`` < 0, barrel) has its source inside the render."""
    if k1 >= 0:
        return 0, 0
    corners = np.array([[0, 0], [width, 0], [0, height], [width, height]], float)
    src = undistorted_pixels(corners, K, k1)
    px = int(np.ceil(max(-src[:, 0].min(), src[:, 0].max() - width, 0))) + 2
    py = int(np.ceil(max(-src[:, 1].min(), src[:, 1].max() - height, 0))) + 2
    return px, py


def undistorted_pixels(pix: np.ndarray, K: np.ndarray, k1: float) -> np.ndarray:
    """Pixels [N, 2] of the distorted photo -> where the pinhole camera K sees the same ray:
    r_d = r_u (1 + k1 r_u^2) solved for r_u by Newton's method (monotone for barrel lenses
    while 1 + 3 k1 r_u^2 > 0, far beyond a phone's corners)."""
    f = np.array([K[0, 0], K[1, 1]])
    c = np.array([K[0, 2], K[1, 2]])
    xd = (np.asarray(pix, float).reshape(-1, 2) - c) / f
    rd = np.linalg.norm(xd, axis=1)
    ru = rd.copy()
    for _ in range(30):
        ru = ru - (ru * (1 + k1 * ru**2) - rd) / (1 + 3 * k1 * ru**2)
    scale = np.where(rd > 0, ru / np.maximum(rd, 1e-300), 1.0)
    return xd * scale[:, None] * f + c


def distort(render: np.ndarray, K: np.ndarray, pad: tuple[int, int], k1: float) -> np.ndarray:
    """The photo a lens with ``k1`` takes: ``render`` is the pinhole image padded by ``pad``
    (x, y) on each side of the photo's frame, whose camera is K."""
    import cv2

    px, py = pad
    H, W = render.shape[0] - 2 * py, render.shape[1] - 2 * px
    y, x = np.mgrid[0:H, 0:W]
    src = undistorted_pixels(np.stack([x.ravel(), y.ravel()], 1).astype(float), K, k1)
    mx = (src[:, 0] + px).reshape(H, W).astype(np.float32)
    my = (src[:, 1] + py).reshape(H, W).astype(np.float32)
    return cv2.remap(render, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
