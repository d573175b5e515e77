"""The nonlinear traction rod of Table 1 and its Gaussian equivalent stiffness.

Reading A (default, the most consistent with Table 1's units): rod force ``f(delta) = k1 d + k2 d|d| + k3 d^3 + k4 d^3|d|
+ ... + k9 d^9`` (N, ``d`` in m) -- the linear term plus eq (44); eq (5) is then its secant
stiffness with the printed factor 2 dropped. Reading B takes eq (5) literally as the secant,
``f = d k_NL(d)``, i.e. twice reading A.

The fit is valid for ``|d| <= DEFLECTION_LIMIT_M`` (4.5 mm; its tangent turns negative at
4.83 mm). For a Gaussian deflection of rms ``sigma`` the equivalent (statistically
linearised) stiffness is ``E[f'(d)]`` (eq 42), closed form in :func:`equivalent_stiffness`;
it peaks at ~4.33e6 N/m near sigma = 1.5 mm and turns negative beyond ~1.96 mm, where the
Gaussian average reaches the fit's diverging tails. ``SIGMA_LIMIT_M`` guards it.

Operating point: a steady rod force ``F`` (traction or braking; the law is odd, so only
``|F|`` matters) holds the rod at the mean deflection ``mu`` with ``f(mu) = F``; the random
deflection ``delta`` rides on it and the equivalent stiffness is ``E[f'(mu + delta)]``
(:func:`equivalent_stiffness_about`), evaluated by quadrature on a fine grid (the closed form
above is its ``mu = 0`` case). :data:`OPERATING_POINTS` names the rod forces used by the study.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import factorial, gamma, pi, sqrt

import numpy as np

#: Table 1 coefficients k1..k9; units N/m^n
TABLE_1 = (2.77e4, 0.0, 1.856e12, 13.56, -2.128e17, -9.858e5, 9.917e21, 2.194e10, -1.622e26)
#: deflection beyond which the polynomial fit is not trusted (m)
DEFLECTION_LIMIT_M = 4.5e-3
#: rms deflection beyond which the Gaussian equivalent stiffness is not trusted (m): 3 sigma = 4.5 mm
SIGMA_LIMIT_M = 1.5e-3
READING_FACTOR = {"A": 1.0, "B": 2.0}
#: steady force per rod (N) at the study's operating points (ASSUMED, not in the paper):
#: coasting carries none; "traction" is the carbody's share of a 16-car train's running
#: resistance at 300 km/h (~80 kN / 16 cars / 2 rods); "braking" decelerates the 16 900 kg
#: carbody at a service rate of 0.7 m/s^2 through its two rods.
OPERATING_POINTS = {"coasting": 0.0, "traction": 2.5e3, "braking": -16900.0 * 0.7 / 2}


class RodRangeError(ValueError):
    """The rod deflection left the range in which Table 1's fit is valid."""


def _factor(reading: str) -> float:
    try:
        return READING_FACTOR[reading]
    except KeyError:
        raise ValueError(f"traction-rod reading must be 'A' or 'B', not {reading!r}") from None


# f(d) = P_odd(d) + |d| P_even(d): polynomial coefficients (highest power first) for np.polyval
_ODD = np.zeros(10)
_EVEN = np.zeros(9)
for _n, _k in enumerate(TABLE_1, start=1):
    if _n % 2:
        _ODD[9 - _n] = _k  # k d^n
    else:
        _EVEN[9 - (_n - 1) - 1] = _k  # k d^(n-1) |d|
_ODD_D = np.polyder(_ODD)
_EVEN_D = np.polyder(_EVEN)


def rod_force(delta_m: np.ndarray, reading: str = "A", scale: float = 1.0) -> np.ndarray:
    """Rod force (N) for deflection ``delta_m`` (m), any shape; the polynomial itself, unguarded."""
    d = np.asarray(delta_m, dtype=float)
    return scale * _factor(reading) * (np.polyval(_ODD, d) + np.abs(d) * np.polyval(_EVEN, d))


def rod_tangent(delta_m: np.ndarray, reading: str = "A", scale: float = 1.0) -> np.ndarray:
    """Tangent stiffness df/dd (N/m), any shape."""
    d = np.asarray(delta_m, dtype=float)
    a = np.abs(d)
    return scale * _factor(reading) * (np.polyval(_ODD_D, d) + np.sign(d) * np.polyval(_EVEN, d)
                                       + a * np.polyval(_EVEN_D, d))


def guarded_rod_force(delta_m: np.ndarray, reading: str = "A", scale: float = 1.0,
                      limit_m: float = DEFLECTION_LIMIT_M) -> np.ndarray:
    """Rod force continued linearly (with the tangent at the limit) beyond ``|d| > limit_m``.

    Used by the time integration so that a rare excursion cannot run into the fit's
    negative-stiffness tails; callers count the excursions.
    """
    d = np.asarray(delta_m, dtype=float)
    if np.all(np.abs(d) <= limit_m):
        return rod_force(d, reading, scale)
    inside = np.clip(d, -limit_m, limit_m)
    return rod_force(inside, reading, scale) + rod_tangent(inside, reading, scale) * (d - inside)


def _horner(coefficients: tuple[float, ...], x: float) -> float:
    """``np.polyval`` on one Python float: the same operations in the same order (bit-identical)."""
    y = 0.0
    for c in coefficients:
        y = y * x + c
    return y


_ODD_T, _EVEN_T, _ODD_D_T, _EVEN_D_T = (tuple(float(c) for c in p) for p in (_ODD, _EVEN, _ODD_D, _EVEN_D))


def scalar_guarded_rod_force(reading: str = "A", scale: float = 1.0, limit_m: float = DEFLECTION_LIMIT_M):
    """:func:`guarded_rod_force` for a pair of Python floats ``(d0, d1)`` (m) -> ``(f0, f1)`` (N),
    bit-identical to the array version (the same IEEE operations in the same order) and some 20
    times faster on two rods, for the time integration's step loop."""
    gain = scale * _factor(reading)

    def force(d: float) -> float:
        return gain * (_horner(_ODD_T, d) + abs(d) * _horner(_EVEN_T, d))

    def tangent(d: float) -> float:
        sign = float((d > 0) - (d < 0))
        return gain * (_horner(_ODD_D_T, d) + sign * _horner(_EVEN_T, d) + abs(d) * _horner(_EVEN_D_T, d))

    def continued(d: float) -> float:  # the array version's clip branch, element by element
        inside = min(max(d, -limit_m), limit_m)
        return force(inside) + tangent(inside) * (d - inside)

    def pair(d0: float, d1: float) -> tuple[float, float]:
        if abs(d0) <= limit_m and abs(d1) <= limit_m:
            return force(d0), force(d1)
        return continued(d0), continued(d1)

    return pair


def _abs_moment(p: int, sigma: float) -> float:
    """E|d|^p for a zero-mean Gaussian of rms sigma."""
    return sigma**p * 2 ** (p / 2) * gamma((p + 1) / 2) / sqrt(pi)


def equivalent_stiffness(sigma_m: float, reading: str = "A", scale: float = 1.0,
                         guard: str = "raise") -> float:
    """``E[f'(d)]`` for zero-mean Gaussian ``d`` with rms ``sigma_m`` (N/m).

    Closed form: ``k1 + 3k3 s^2 + 15k5 s^4 + 105k7 s^6 + 945k9 s^8 + sqrt(2/pi)(2k2 s + 8k4 s^3
    + 48k6 s^5 + 384k8 s^7)``. ``guard``: "raise" (RodRangeError beyond SIGMA_LIMIT_M),
    "clamp" (use SIGMA_LIMIT_M) or "none".
    """
    s = float(sigma_m)
    if s < 0:
        raise ValueError("rms deflection must be non-negative")
    if s > SIGMA_LIMIT_M:
        if guard == "raise":
            raise RodRangeError(f"rod rms deflection {s * 1e3:.3f} mm exceeds the fit's validity "
                                f"({SIGMA_LIMIT_M * 1e3:.2f} mm)")
        if guard == "clamp":
            s = SIGMA_LIMIT_M
    total = 0.0
    for n, k in enumerate(TABLE_1, start=1):
        if n % 2:  # k d^n -> n k E[d^(n-1)], E[d^(2m)] = (2m-1)!! s^(2m)
            m = n - 1
            double_fact = factorial(m) // (2 ** (m // 2) * factorial(m // 2)) if m else 1
            total += n * k * double_fact * s**m
        else:  # k d^(n-1)|d| -> n k E[|d|^(n-1)]
            total += n * k * _abs_moment(n - 1, s)
    return scale * _factor(reading) * total


def mean_deflection(force_n: float, reading: str = "A", scale: float = 1.0) -> float:
    """The static deflection ``mu`` (m) with ``f(mu) = force_n``; RodRangeError beyond the fit."""
    from scipy.optimize import brentq

    F = float(force_n)
    if F == 0.0:
        return 0.0
    limit = DEFLECTION_LIMIT_M
    f_max = float(rod_force(limit, reading, scale))
    if abs(F) >= f_max:
        raise RodRangeError(f"rod preload {F:.0f} N needs more than the fit's {limit * 1e3:.1f} mm "
                            f"(at most {f_max:.0f} N)")
    mu = brentq(lambda d: float(rod_force(d, reading, scale)) - abs(F), 0.0, limit, xtol=1e-12)
    return float(np.sign(F) * mu)


_QUADRATURE_Z = np.linspace(-8.0, 8.0, 1601)
_QUADRATURE_W = np.exp(-0.5 * _QUADRATURE_Z**2) / np.sqrt(2 * np.pi) * (_QUADRATURE_Z[1] - _QUADRATURE_Z[0])


def equivalent_stiffness_about(mean_m: float, sigma_m: float, reading: str = "A", scale: float = 1.0) -> float:
    """``E[f'(mu + delta)]`` (N/m) for Gaussian ``delta`` of rms ``sigma_m`` about ``mu = mean_m``.

    Trapezoidal quadrature over +-8 sigma (1601 points; the tangent is continuous, so the
    error is far below 1e-6 relative); ``sigma_m = 0`` gives the tangent at ``mu``.
    """
    if sigma_m < 0:
        raise ValueError("rms deflection must be non-negative")
    if sigma_m == 0:
        return float(rod_tangent(mean_m, reading, scale))
    return float(np.dot(_QUADRATURE_W, rod_tangent(mean_m + sigma_m * _QUADRATURE_Z, reading, scale)))


def secant_stiffness(delta_m: np.ndarray, reading: str = "A", scale: float = 1.0) -> np.ndarray:
    """f(d)/d (N/m), shape of ``delta_m`` (non-zero deflections)."""
    d = np.asarray(delta_m, dtype=float)
    return rod_force(d, reading, scale) / d


@dataclass(frozen=True)
class RodLaw:
    """One rod's constitutive law: ``kind`` "linear" (``stiffness`` N/m) or "nonlinear"
    (Table 1 polynomial, ``reading`` A/B, times ``scale``)."""

    kind: str = "linear"
    stiffness: float = 5.77e6
    reading: str = "A"
    scale: float = 1.0
    preload_n: float = 0.0

    def __post_init__(self):
        if self.kind not in ("linear", "nonlinear"):
            raise ValueError(f"rod law must be 'linear' or 'nonlinear', not {self.kind!r}")
        _factor(self.reading)

    @property
    def mean_deflection_m(self) -> float:
        """Static deflection under ``preload_n`` (0 for the linear law: its k does not depend on it)."""
        if not self.nonlinear or self.preload_n == 0.0:
            return 0.0
        return mean_deflection(self.preload_n, self.reading, self.scale)

    def out_of_range(self, sigma_m: float) -> bool:
        """True where the Gaussian average leaves the fit: ``|mu| + 3 sigma`` beyond 4.5 mm."""
        return bool(self.nonlinear and abs(self.mean_deflection_m) + 3 * sigma_m > DEFLECTION_LIMIT_M)

    @property
    def nonlinear(self) -> bool:
        return self.kind == "nonlinear"

    def k_eq(self, sigma_m: float, guard: str = "clamp") -> float:
        """Equivalent stiffness at rms deflection ``sigma_m`` (N/m)."""
        if not self.nonlinear:
            return self.stiffness
        if self.preload_n == 0.0:
            return equivalent_stiffness(sigma_m, self.reading, self.scale, guard)
        mu = self.mean_deflection_m
        s = float(sigma_m)
        if guard == "clamp":
            s = min(s, max((DEFLECTION_LIMIT_M - abs(mu)) / 3, 0.0))
        elif guard == "raise" and self.out_of_range(s):
            raise RodRangeError(f"rod deflection {mu * 1e3:.2f} mm +- 3 x {s * 1e3:.2f} mm leaves the fit")
        return equivalent_stiffness_about(mu, s, self.reading, self.scale)

    def force(self, delta_m: np.ndarray) -> np.ndarray:
        """Dynamic rod force (N) about the preload, guarded beyond the fit's range for the nonlinear law."""
        if not self.nonlinear:
            return self.stiffness * np.asarray(delta_m, dtype=float)
        mu = self.mean_deflection_m
        if mu == 0.0:
            return guarded_rod_force(delta_m, self.reading, self.scale)
        d = np.asarray(delta_m, dtype=float)
        return guarded_rod_force(mu + d, self.reading, self.scale) - self.preload_n

    def pair_force(self):
        """:meth:`force` for two Python floats: a function ``(d0, d1) -> (f0, f1)`` (m -> N),
        bit-identical to ``force(np.array([d0, d1]))``; the mean deflection is solved once here."""
        if not self.nonlinear:
            k = self.stiffness
            return lambda d0, d1: (k * d0, k * d1)
        mu, preload = self.mean_deflection_m, self.preload_n
        pair = scalar_guarded_rod_force(self.reading, self.scale)
        if mu == 0.0:
            return pair

        def about_preload(d0: float, d1: float) -> tuple[float, float]:
            f0, f1 = pair(mu + d0, mu + d1)
            return f0 - preload, f1 - preload

        return about_preload

    def describe(self) -> dict:
        if self.nonlinear:
            return {"kind": "nonlinear", "reading": self.reading, "scale": self.scale,
                    "preload_n": self.preload_n, "mean_deflection_m": self.mean_deflection_m}
        return {"kind": "linear", "stiffness_n_per_m": self.stiffness}
