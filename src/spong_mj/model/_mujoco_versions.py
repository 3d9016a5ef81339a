"""The one place that knows which MuJoCo is installed: 3.17 and 4.x (`mujoco>=3.17,<5`).

The package's C side (the model, M and the bias forces, the C loop, validation, rendering) calls only the
API that 3.17 and 4.x share.  MJX stays `mujoco-mjx==3.17.0` on both; its `put_model` copies every
`MjModel` field its `Model` names, and 4.x removed one of them (`geom_solmix`, the contact parameters'
mixing weight, replaced by priorities): `for_mjx` lends MJX a view of the model with that field at
MuJoCo's default (1 for every geom; the acrobot's geoms never collide, so MJX never reads it).
"""

from __future__ import annotations

import mujoco
import numpy as np

# the fields MJX 3.17 copies that this MuJoCo lacks, each with the value MuJoCo 3.17 gives it by default
_DEFAULTS = {"geom_solmix": lambda m: np.ones(m.ngeom)}
_MISSING = tuple(name for name in _DEFAULTS if not hasattr(mujoco.MjModel, name))


class _ModelForMJX:
    """An MjModel with the fields MJX 3.17 reads that this MuJoCo removed, at their defaults."""

    def __init__(self, model: mujoco.MjModel, missing=_MISSING):
        self._model = model
        for name in missing:
            setattr(self, name, _DEFAULTS[name](model))

    def __getattr__(self, name):
        return getattr(self._model, name)


def for_mjx(model: mujoco.MjModel):
    """`model` as `mujoco.mjx.put_model` (3.17) reads it: itself on MuJoCo 3.17, a view on 4.x."""
    return _ModelForMJX(model) if _MISSING else model
