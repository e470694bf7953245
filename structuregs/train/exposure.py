"""Per-photo exposure and white balance, learned in the fit (``train.exposure``).

A phone sets exposure and white balance for every photo anew: the same surface is brighter in
one photo than in the next. Fitted as it is, that difference has to go somewhere, and it goes
into the Gaussians (view-dependent colour, floaters in front of the dark photos) or into the
motion (a part that looks different between the states). As 3DGS's appearance embedding and
nerfstudio's camera optimiser do, each photo gets a colour transform applied to the render
before the image loss:

- ``gain``: a gain and a bias per channel (6 numbers per photo);
- ``affine``: a 3x3 colour matrix and a bias (12 numbers per photo).

Both start at the identity, learn at a small rate (``train.lr.exposure``) and are pulled back
to it by ``train.weights.exposure`` x their mean squared offset from it. The first photo of the
reference state stays at the identity (the Gaussians' colours are those of that photo), with
``exposure_anchor`` on; without it, the regulariser alone fixes the overall level.

The render is the object composited on the training background; the transform acts on the
object's light (render minus background), the bias only inside the photo's mask, so the
background stays the background.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from structuregs.errors import FitError

EXPOSURE_MODES = ("off", "gain", "affine")


class PhotoExposure:
    """The colour transforms of every photo of every state (training data order)."""

    def __init__(
        self, views: Sequence[int], mode: str, device: torch.device | str, anchor: bool = True
    ) -> None:
        if mode not in EXPOSURE_MODES[1:]:
            raise FitError(f"train.exposure = {mode!r}: choose one of {', '.join(EXPOSURE_MODES)}")
        self.mode, self.anchor = mode, anchor
        # offsets from the identity [V, 3, 4]: columns 0-2 the colour matrix, column 3 the bias
        self.params = [torch.zeros(int(v), 3, 4, device=device, requires_grad=True) for v in views]
        free = torch.zeros(3, 4, device=device)
        if mode == "gain":
            free[range(3), range(3)] = 1.0
            free[:, 3] = 1.0
        else:
            free[:] = 1.0
        self.free = free  # [3, 4] which entries this mode learns

    def _offsets(self, state: int, idx: torch.Tensor) -> torch.Tensor:  # [C, 3, 4]
        D = self.params[state][idx] * self.free
        if self.anchor and state == 0:
            D = D * (idx != 0).to(D.dtype)[:, None, None]
        return D

    def apply(
        self,
        colors: torch.Tensor,  # [C, H, W, 3] the render on the background
        state: int,
        idx: torch.Tensor,  # [C] view indices in the state's data
        masks: torch.Tensor,  # [C, H, W] the photos' object masks
        background: torch.Tensor,  # [3]
    ) -> torch.Tensor:
        D = self._offsets(state, idx)
        A = torch.eye(3, device=colors.device) + D[:, :, :3]
        obj = colors - background
        out = torch.einsum("cij,chwj->chwi", A, obj) + background
        return out + D[:, None, None, :, 3] * masks[..., None]

    def penalty(self) -> torch.Tensor:
        """Mean squared offset from the identity of the learned entries."""
        n = self.free.sum() * sum(p.shape[0] for p in self.params)
        return sum(((p * self.free) ** 2).sum() for p in self.params) / n.clamp_min(1)

    def gains(self, state: int) -> torch.Tensor:
        """[V, 3] the diagonal of each photo's colour matrix (its exposure x white balance)."""
        idx = torch.arange(self.params[state].shape[0], device=self.free.device)
        D = self._offsets(state, idx).detach()
        return 1.0 + D[:, range(3), range(3)]

    def state_dict(self) -> dict:
        return {
            "mode": self.mode,
            "anchor": self.anchor,
            "params": [p.detach().cpu() for p in self.params],
        }

    def load_state_dict(self, d: dict) -> None:
        with torch.no_grad():
            for p, q in zip(self.params, d["params"]):
                p.copy_(q.to(p.device))
