"""The bogie-base anti-peaks (analysis.spectra.bogie_base_anti_peaks_hz) against the zeros of
the bogie-base filter found numerically, and refused for delays no vehicle has: the list was
built in a while loop that, for a negative delay (a session file's ``speed_kmh = -300``), ran
until the address space was full."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from analysis.spectra import MAX_ANTI_PEAKS, bogie_base_anti_peaks_hz


def filter_zeros_hz(delay_s: float, f_max_hz: float, symmetric: bool) -> list[float]:
    """Zeros in (0, f_max] of the bogie-base filter's magnitude, |cos(pi f tau)| (front and rear
    input in phase) or |sin(pi f tau)| (in antiphase), bracketed on a grid and refined by brentq."""
    g = (lambda f: np.cos(np.pi * f * delay_s)) if symmetric else (lambda f: np.sin(np.pi * f * delay_s))
    grid = np.linspace(1e-6, f_max_hz, 200_001)
    v = g(grid)
    out = [brentq(g, a, b, xtol=1e-12) for a, b, va, vb in zip(grid[:-1], grid[1:], v[:-1], v[1:]) if va * vb < 0]
    return out


@pytest.mark.parametrize("delay_s,f_max_hz", [(0.21, 49.0), (0.21, 199.0), (2.0, 20.1), (0.0013, 2000.0)])  # f_max off a zero
@pytest.mark.parametrize("symmetric", [True, False])
def test_anti_peaks_are_the_zeros_of_the_bogie_base_filter(delay_s, f_max_hz, symmetric):
    got = bogie_base_anti_peaks_hz(delay_s, f_max_hz, symmetric)
    ref = filter_zeros_hz(delay_s, f_max_hz, symmetric)
    assert len(got) == len(ref) > 0
    assert np.allclose(got, ref, rtol=0, atol=1e-6)


def test_none_below_the_first():
    assert bogie_base_anti_peaks_hz(0.21, 2.0) == []  # the first is 1 / (2 * 0.21) = 2.38 Hz
    assert bogie_base_anti_peaks_hz(1e-300, 200.0) == []


@pytest.mark.parametrize("delay_s", [-0.21, 0.0, -0.0, float("nan"), float("inf"), -float("inf")])
def test_a_delay_that_is_not_positive_and_finite_is_refused(delay_s):
    with pytest.raises(ValueError, match="must be finite and > 0"):
        bogie_base_anti_peaks_hz(delay_s, 200.0)


@pytest.mark.parametrize("delay_s", [1e300, 1e308, MAX_ANTI_PEAKS / 200.0 * 1.01])
def test_more_anti_peaks_than_can_be_shown_are_refused(delay_s):
    with pytest.raises(ValueError, match="anti-peaks below 200 Hz"):
        bogie_base_anti_peaks_hz(delay_s, 200.0)


def test_the_longest_recordable_delay_still_listed():
    from rig.session_checks import ROOT_RANGES

    longest = ROOT_RANGES["bogie_delay_s"][1]
    got = bogie_base_anti_peaks_hz(longest, 200.0)
    assert len(got) == int(200.0 * longest)  # (2k+1)/(2 tau) <= f_max: k < f_max tau
