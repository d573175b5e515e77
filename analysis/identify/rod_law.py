"""The traction rod's bush as identification models it: a linear rod plus the hardening of
Table 1's law, scaled (``rod_bush_hardening``).

Rod force (model scale, N, ``d`` the rod's elongation in m)::

    f(d) = k_t d + s h(d),   h(d) = (F(phi d) - k1 phi d) / phi^4

``F`` is Table 1's polynomial at full scale (:func:`analysis.traction_rod.guarded_rod_force`,
reading A, continued with its tangent beyond 4.5 mm full scale), ``k1`` its linear term and
``phi`` the length scale: ``h`` is every term of Table 1 above the linear one at model scale
(``k_n phi^(n-4) d^n``). ``k_t`` is the small-amplitude stiffness and ``s`` a dimensionless
scale on the law's shape; at full scale the same ``s`` scales Table 1's hardening.

From a measured deflection ``d(t)`` the equivalent linear stiffness (the least-squares linear
rod, what a linear fit returns) is ``k_eq = k_t + s E[h(d) d] / E[d^2]``; for a Gaussian ``d``
of rms ``sigma`` this equals ``k_t + s (E[F'(D)] - k1)`` with ``D`` of rms ``phi sigma``
(:class:`BushRodLaw`, used by the full-scale equivalent linearisation).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis.traction_rod import DEFLECTION_LIMIT_M, SIGMA_LIMIT_M, TABLE_1, equivalent_stiffness, guarded_rod_force


def hardening_force(delta_m: np.ndarray, length_scale: float) -> np.ndarray:
    """``h(d)`` (N) at model scale for rod elongations ``delta_m`` (m), any shape."""
    phi = float(length_scale)
    D = phi * np.asarray(delta_m, dtype=float)
    return (guarded_rod_force(D, "A") - TABLE_1[0] * D) / phi**4


@dataclass(frozen=True)
class DeflectionMoments:
    """What a measured rod deflection says about the bush: ``rms_m`` (m) and the moments
    ``e_hd = E[h(d) d]`` (N m), ``e_dd = E[d^2]`` (m^2) of the deflection about its mean."""

    rms_m: float
    e_hd: float
    e_dd: float

    @classmethod
    def of(cls, delta_m: np.ndarray, length_scale: float) -> "DeflectionMoments":
        d = np.asarray(delta_m, dtype=float)
        return cls(float(np.sqrt(np.mean(d * d))), float(np.mean(hardening_force(d, length_scale) * d)),
                   float(np.mean(d * d)))

    @property
    def hardening_per_scale_n_per_m(self) -> float:
        """``E[h(d) d] / E[d^2]``: the equivalent stiffness added per unit of ``s`` (N/m)."""
        return self.e_hd / self.e_dd if self.e_dd > 0 else 0.0


def equivalent_linear_stiffness(k_t_n_per_m: float, scale: float, moments: list[DeflectionMoments]) -> float:
    """``k_t + s sum E[h d] / sum E[d^2]`` over the rods (one least-squares linear stiffness for all)."""
    e_dd = sum(m.e_dd for m in moments)
    e_hd = sum(m.e_hd for m in moments)
    return float(k_t_n_per_m + (scale * e_hd / e_dd if e_dd > 0 else 0.0))


@dataclass(frozen=True)
class BushRodLaw:
    """Full-scale rod law ``k_t D + s (F(D) - k1 D)`` for the equivalent linearisation
    (:func:`analysis.equivalent_linearisation.evaluate`; same interface as ``RodLaw``)."""

    stiffness: float
    hardening_scale: float
    preload_n: float = 0.0
    kind: str = "linear+hardening"
    nonlinear: bool = True
    mean_deflection_m: float = 0.0

    def k_eq(self, sigma_m: float, guard: str = "clamp") -> float:
        """Gaussian equivalent stiffness at rms deflection ``sigma_m`` (N/m)."""
        return float(self.stiffness + self.hardening_scale * (equivalent_stiffness(sigma_m, "A", 1.0, guard)
                                                              - TABLE_1[0]))

    def out_of_range(self, sigma_m: float) -> bool:
        return bool(3 * sigma_m > DEFLECTION_LIMIT_M)

    def describe(self) -> dict:
        return {"kind": self.kind, "stiffness_n_per_m": self.stiffness, "hardening_scale": self.hardening_scale,
                "hardening": "Table 1 above its linear term (reading A)", "sigma_limit_m": SIGMA_LIMIT_M}
