"""Masks that cover every pixel (images without alpha) carve nothing: a clear error instead of
a box the size of the cameras' common view."""

import dataclasses

import numpy as np
import pytest
from _init_synth import drawer_capture

from structuregs.errors import FitError
from structuregs.model.init import InitConfig, initialize_parts


def _opaque(state):
    return dataclasses.replace(
        state, views=[dataclasses.replace(v, mask=np.ones_like(v.mask)) for v in state.views]
    )


def test_all_opaque_masks_are_an_error_naming_the_state():
    cap = drawer_capture(n_views=8, size=32)
    for s, name in ((0, "start"), (1, "end")):
        states = list(cap.states)
        states[s] = _opaque(states[s])
        bad = dataclasses.replace(cap, states=tuple(states))
        with pytest.raises(
            FitError, match=f"state '{name}': the object mask covers the whole image in all 8 views"
        ):
            initialize_parts(bad, InitConfig(resolution=24))
    # one opaque view among real masks is still carved by the others
    views = list(cap.end.views)
    views[2] = dataclasses.replace(views[2], mask=np.ones_like(views[2].mask))
    ok = dataclasses.replace(cap, states=(cap.start, dataclasses.replace(cap.end, views=views)))
    assert initialize_parts(ok, InitConfig(resolution=24)).num_parts == 2
