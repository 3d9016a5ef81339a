"""The MuJoCo seam (spong_mj.model._mujoco_versions): MJX 3.17 reads the model on MuJoCo 3.17 and 4.x."""

from types import SimpleNamespace

import mujoco
import numpy as np

from spong_mj.engines.mjx_model import put_mjx
from spong_mj.model._mujoco_versions import _ModelForMJX, for_mjx


def test_mjx_reads_the_whole_model_on_this_mujoco(model):
    view = for_mjx(model.mj)
    # MuJoCo 3.17's value (the MJCF default) or, on 4.x, the stand-in at that default
    assert np.array_equal(np.asarray(view.geom_solmix), np.ones(model.mj.ngeom)) and model.mj.ngeom > 0
    assert view.nq == model.mj.nq and np.array_equal(view.body_mass, model.mj.body_mass)
    assert (view is model.mj) == hasattr(mujoco.MjModel, "geom_solmix")
    mx = put_mjx(model, strip=False)
    assert mx.ngeom == model.mj.ngeom and np.allclose(np.asarray(mx.body_mass), model.mj.body_mass)


def test_a_removed_field_is_lent_at_its_default_and_the_rest_read_through():
    older = SimpleNamespace(ngeom=3, nq=2)
    view = _ModelForMJX(older, ("geom_solmix",))
    assert view.geom_solmix.tolist() == [1.0, 1.0, 1.0] and view.nq == 2
