"""Subprocess entry point for one CoACD run: ``python -m exporters._coacd_worker IN.npz OUT.npz``.

IN.npz holds ``vertices`` [V, 3], ``faces`` [F, 3] and ``params`` (a JSON string of
``coacd.run_coacd`` keyword arguments). OUT.npz gets ``count`` and ``v{i}``/``f{i}`` per hull.
CoACD can abort the whole process on a bad mesh, which is why this runs in its own process.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def main(argv: list[str]) -> int:
    src, dst = argv[1], argv[2]
    import coacd

    coacd.set_log_level("error")
    data = np.load(src)
    params = json.loads(str(data["params"]))
    mesh = coacd.Mesh(np.asarray(data["vertices"], float), np.asarray(data["faces"], np.int64))
    parts = coacd.run_coacd(mesh, **params)
    out: dict[str, np.ndarray] = {"count": np.array(len(parts))}
    for i, (v, f) in enumerate(parts):
        out[f"v{i}"] = np.asarray(v, float)
        out[f"f{i}"] = np.asarray(f, np.int64)
    # numpy's stub types **kwds against savez's own allow_pickle: bool keyword
    np.savez(dst, **out)  # type: ignore[arg-type]
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
