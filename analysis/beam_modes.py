"""Free-free Euler-Bernoulli beam modes and the first torsion mode of the carbody.

Coordinates: ``x`` (m) measured from the carbody rear end, ``0 <= x <= L``.
Bending: ``X_n(x) = cosh(b x) + cos(b x) - sigma_n (sinh(b x) + sin(b x))`` with
``b = beta_n L / L``; normalised so that ``integral_0^L X_n^2 dx = L``: the modal
mass of each mode is the carbody mass.
Torsion: ``sqrt(2) cos(pi x / L)``, normalised the same way.
"""
from __future__ import annotations

import numpy as np

#: beta_n * L for the first free-free bending modes (roots of cos(bL) cosh(bL) = 1)
BETA_L = (4.730040745, 7.853204624, 10.995607838, 14.137165491, 17.278759657)
#: sigma_n = (cosh bL - cos bL) / (sinh bL - sin bL)
SIGMA = tuple((np.cosh(b) - np.cos(b)) / (np.sinh(b) - np.sin(b)) for b in BETA_L)


def beta_l(mode: int) -> float:
    """beta_n * L for bending mode ``mode`` (1-based); asymptotic (2n+1) pi/2 beyond the table."""
    if mode < 1:
        raise ValueError("bending modes are numbered from 1")
    if mode <= len(BETA_L):
        return BETA_L[mode - 1]
    return (2 * mode + 1) * np.pi / 2


def _sigma(mode: int) -> float:
    if mode <= len(SIGMA):
        return SIGMA[mode - 1]
    return 1.0  # (cosh - cos)/(sinh - sin) -> 1 for large beta L


def bending_shape(mode: int, x_m: np.ndarray | float, length_m: float) -> np.ndarray:
    """Mode shape X_n(x) (dimensionless), shape of ``x_m``."""
    b = beta_l(mode) / length_m
    x = np.asarray(x_m, dtype=float)
    bx = b * x
    s = _sigma(mode)
    if mode <= 5:
        return np.cosh(bx) + np.cos(bx) - s * (np.sinh(bx) + np.sin(bx))
    # stable form for high modes: cosh - sigma sinh evaluated as decaying exponentials
    return _high_mode(bx, b * length_m, mode, derivative=False)


def bending_slope(mode: int, x_m: np.ndarray | float, length_m: float) -> np.ndarray:
    """Slope X_n'(x) in 1/m, shape of ``x_m``."""
    b = beta_l(mode) / length_m
    x = np.asarray(x_m, dtype=float)
    bx = b * x
    s = _sigma(mode)
    if mode <= 5:
        return b * (np.sinh(bx) - np.sin(bx) - s * (np.cosh(bx) + np.cos(bx)))
    return b * _high_mode(bx, b * length_m, mode, derivative=True)


def _high_mode(bx: np.ndarray, bl: float, mode: int, derivative: bool) -> np.ndarray:
    # For large beta L the free-free shape is cos(bx) - sin(bx) + e^{-bx} + (-1)^{n+1} e^{-(bL - bx)}
    # (sigma -> 1); exact up to terms of order e^{-bL} (< 1e-19 from mode 6 on).
    sign = 1.0 if mode % 2 else -1.0
    if not derivative:
        return np.cos(bx) - np.sin(bx) + np.exp(-bx) + sign * np.exp(-(bl - bx))
    return -np.sin(bx) - np.cos(bx) - np.exp(-bx) + sign * np.exp(-(bl - bx))


def torsion_shape(x_m: np.ndarray | float, length_m: float) -> np.ndarray:
    """First free-free torsion shape ``sqrt(2) cos(pi x / L)``."""
    return np.sqrt(2.0) * np.cos(np.pi * np.asarray(x_m, dtype=float) / length_m)


def uniform_beam_frequency_hz(mode: int, first_mode_hz: float) -> float:
    """Frequency of bending mode ``mode`` of a uniform beam whose first mode is ``first_mode_hz``."""
    return first_mode_hz * (beta_l(mode) / beta_l(1)) ** 2
