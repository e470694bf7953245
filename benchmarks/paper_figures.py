"""The StructureGS paper's own numbers ("Ours" rows) that the benchmark tables print beside ours,
and which of our objects each paper scene is compared with.

Per-scene results: supplementary table "Quantitative per-scene results on the PARIS dataset"
(synthetic scenes); DTA-Multi: Table 3 (per part; averaged over the two parts here, revolute-only
metrics over the revolute parts). PARIS means: Table 2. Units as in the paper: degrees, meters,
Chamfer (PARIS convention: squared distances, both directions summed) x 1000. PSNR/SSIM are only
reported as means. The prismatic "Geo Dist" of Blade and Storage is a translation error (m).
"""

from __future__ import annotations


def _scene(ang, pos, geo, trans, cds, cdm, cdw) -> dict:
    return {
        "axis_error_deg": ang,
        "pivot_error": pos,
        "geodesic_error_deg": geo,
        "translation_error": trans,
        "cd_static": cds,
        "cd_movable": cdm,
        "cd_whole": cdw,
    }


PAPER: dict[str, dict[str, dict]] = {
    "dense": {
        "PARIS Foldchair": _scene(0.019, 0.000, 0.027, None, 0.358, 1.083, 0.227),
        "PARIS Fridge": _scene(0.055, 0.000, 0.068, None, 0.880, 0.562, 0.847),
        "PARIS Laptop": _scene(0.083, 0.000, 0.055, None, 0.374, 0.173, 0.281),
        "PARIS Oven": _scene(0.019, 0.000, 0.027, None, 1.503, 0.309, 1.368),
        "PARIS Scissor": _scene(0.092, 0.000, 0.062, None, 0.279, 0.249, 0.248),
        "PARIS Stapler": _scene(0.128, 0.003, 0.163, None, 5.360, 1.123, 0.881),
        "PARIS USB": _scene(0.059, 0.001, 0.068, None, 0.860, 0.663, 0.745),
        "PARIS Washer": _scene(0.096, 0.000, 0.055, None, 4.083, 7.639, 2.985),
        "PARIS Blade": _scene(0.292, None, None, 0.001, 0.311, 1.083, 0.175),
        "PARIS Storage": _scene(0.034, None, None, 0.000, 1.576, 1.113, 1.441),
        # DTA-Multi (Table 3), means over the two movable parts
        "DTA Fridge": _scene(
            (0.445 + 0.119) / 2,
            (0.003 + 0.002) / 2,
            (1.301 + 0.217) / 2,
            None,
            5.888,
            (0.736 + 1.078) / 2,
            4.699,
        ),
        "DTA Storage": _scene(
            (2.165 + 0.542) / 2, 0.017, 0.292, None, 3.336, (0.553 + 4.184) / 2, 3.238
        ),
        # Table 2: means over the 10 PARIS synthetic scenes (8 revolute, 2 prismatic)
        "PARIS mean": {
            **_scene(0.088, 0.001, 0.066, 0.001, 1.558, 1.400, 0.919),
            "psnr": 43.39,
            "ssim": 0.995,
        },
    },
    "sparse": {
        "PARIS Foldchair": _scene(0.935, 0.001, 1.207, None, 3.483, 5.244, 1.560),
        "PARIS Fridge": _scene(1.061, 0.024, 4.121, None, 1.256, 0.890, 1.166),
        "PARIS Laptop": _scene(0.280, 0.001, 0.267, None, 0.297, 0.151, 0.251),
        "PARIS Oven": _scene(0.506, 0.011, 3.531, None, 1.749, 0.508, 1.596),
        "PARIS Scissor": _scene(0.117, 0.000, 0.088, None, 0.326, 0.288, 0.302),
        "PARIS Stapler": _scene(0.911, 0.004, 0.626, None, 3.708, 1.071, 0.714),
        "PARIS USB": _scene(0.099, 0.001, 0.088, None, 0.749, 3.263, 1.011),
        "PARIS Washer": _scene(0.466, 0.014, 1.046, None, 5.046, 3.909, 3.935),
        "PARIS Blade": _scene(0.852, None, None, 0.080, 0.348, 0.967, 0.204),
        "PARIS Storage": _scene(1.786, None, None, 0.004, 2.606, 3.522, 2.462),
        "PARIS mean": {
            **_scene(0.701, 0.007, 1.305, 0.042, 1.957, 1.982, 1.320),
            "psnr": 33.264,
            "ssim": 0.969,
        },
    },
}

COUNTERPART: dict[str, tuple[str, str]] = {
    # our object -> (paper scene, how comparable). None of these is the same object instance:
    # ours are our own renders of other PartNet-Mobility instances (or procedural objects), so
    # a side-by-side is indicative only.
    "gensim2_stapler_press_103099": ("PARIS Stapler", "same category (stapler, 1 revolute)"),
    "gensim2_drawer_20453": ("PARIS Storage", "same category (storage, 1 prismatic drawer)"),
    "sapien_storage_40147": ("DTA Storage", "same category and joints (door + drawer)"),
    "gapartnet_storage_45780": ("DTA Fridge", "same joints only (2 revolute doors)"),
    "gensim2_microwave_7304": ("PARIS Oven", "same joints only (1 revolute door on a box)"),
    "builtin:laptop": ("PARIS Laptop", "same category (procedural laptop)"),
    "builtin:drawer": ("PARIS Storage", "same joints (procedural cabinet, 1 prismatic drawer)"),
    "builtin:two_door": ("DTA Fridge", "same joints only (procedural, 2 revolute doors)"),
}
