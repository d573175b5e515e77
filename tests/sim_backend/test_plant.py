"""The exact-ZOH block simulation against scipy's dlsim on the same discretisation."""
from __future__ import annotations

import numpy as np
import scipy.signal

from analysis.scale_model import ScaleModel, ScaleModelOptions
from sim_backend.backend import model_state_space
from sim_backend.plant import ZohPlant


def test_blockwise_equals_dlsim_whatever_the_block_size():
    model = ScaleModel()
    A, B, C, D = model_state_space(model, ["carbody_centre_z", "bogie_front_x", "rod_front_deflection"], 1.3)
    dt = 1 / 2000
    u = np.random.default_rng(5).standard_normal((6000, 2))
    ref = scipy.signal.dlsim(scipy.signal.cont2discrete((A, B, C, D), dt, "zoh")[:4] + (dt,), u)[1]
    for block in (1, 7, 200, 6000):
        plant = ZohPlant(A, B, C, D, dt)
        y = np.vstack([plant.step_block(u[i:i + block]) for i in range(0, len(u), block)])
        np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_disconnected_dof_removed_without_rod():
    model = ScaleModel(ScaleModelOptions(traction_rod=False))
    A, B, C, D = model_state_space(model, ["carbody_centre_z"], 1.0)
    assert A.shape == (2 * (len(model.model.dofs) - 1),) * 2  # x_c is free and unforced
    ZohPlant(A, B, C, D, 1 / 2000)  # diagonalisable once the free DOF is gone


def test_static_gain_matches_stiffness():
    """A constant force settles at K^-1 F: the twin's DC response equals the model's statics."""
    model = ScaleModel()
    A, B, C, D = model_state_space(model, ["bogie_front_z"], 1.0)
    n = A.shape[0] // 2
    Cdisp = np.zeros((1, 2 * n))
    keep = [i for i, d in enumerate(model.model.dofs)]
    Cdisp[0, keep.index(model.model.dofs.index("z_bf"))] = 1.0
    plant = ZohPlant(A, B, Cdisp, np.zeros((1, 2)), 1 / 500)
    y = plant.step_block(np.tile([1.0, 0.0], (60000, 1)))  # 120 s: the lightest mode (xi 0.003) has decayed
    static = np.linalg.solve(model.model.K, model.model.Bf[:, 0])[model.model.dofs.index("z_bf")]
    assert abs(y[-1, 0] - static) < 1e-6 * abs(static)
