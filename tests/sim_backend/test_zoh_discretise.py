"""The ZOH discretisation of the simulated rig (one matrix exponential of the augmented matrix,
so that a session never imports scipy.signal) against closed forms and scipy.signal.cont2discrete."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from sim_backend.independent_twin import RigHardware, assemble
from sim_backend.plant import ZohPlant, zoh_discretise
from sim_backend.rig_units import draw, parse_unit

DT = 1 / 2000


def test_first_order_and_double_integrator_closed_forms():
    a = np.array([-3.0, -250.0, 40.0])  # slow, fast and unstable poles
    b = np.array([[2.0], [-1.0], [0.5]])
    Ad, Bd = zoh_discretise(np.diag(a), b, DT)
    np.testing.assert_allclose(Ad, np.diag(np.exp(a * DT)), rtol=1e-14, atol=0)
    np.testing.assert_allclose(Bd[:, 0], (np.exp(a * DT) - 1) / a * b[:, 0], rtol=1e-12)
    Ad, Bd = zoh_discretise(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), 0.1)
    np.testing.assert_allclose(Ad, [[1.0, 0.1], [0.0, 1.0]], rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(Bd, [[0.1**2 / 2], [0.1]], rtol=1e-14)  # position gains dt^2 / 2 per unit input


@pytest.mark.parametrize("unit", ["nominal", 3])
def test_the_twins_discretisation_equals_scipy_cont2discrete(unit):
    ss = assemble(draw(parse_unit(unit)), RigHardware(), ["carbody_centre_z", "bogie_front_z", "rod_front_deflection"],
                  0.1, 13.0)
    Ad, Bd = zoh_discretise(ss.A, ss.B, DT)
    ref_Ad, ref_Bd, *_ = scipy.signal.cont2discrete((ss.A, ss.B, ss.C, ss.D), DT, method="zoh")
    assert Ad.shape == ref_Ad.shape and Bd.shape == ref_Bd.shape == ss.B.shape
    np.testing.assert_allclose(Ad, ref_Ad, rtol=0, atol=1e-12 * np.abs(ref_Ad).max())
    np.testing.assert_allclose(Bd, ref_Bd, rtol=0, atol=1e-12 * np.abs(ref_Bd).max())
    plant = ZohPlant(ss.A, ss.B, ss.C, ss.D, DT)  # the plant keeps C and D as given (a ZOH leaves them)
    np.testing.assert_array_equal(plant.Cd, ss.C)
    u = np.random.default_rng(2).standard_normal((3000, ss.B.shape[1])) * 0.1
    ref = scipy.signal.dlsim((ref_Ad, ref_Bd, ss.C, ss.D, DT), u)[1]
    y = np.vstack([plant.step_block(u[i:i + 200]) for i in range(0, len(u), 200)])
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-8 * np.abs(ref).max())
