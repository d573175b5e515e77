"""Eigen-analysis of an assembled model ``M x'' + C x' + K x = ...``.

Two independent routes:

- :func:`undamped_modes`: the symmetric generalised problem ``K phi = w^2 M phi``
  (``scipy.linalg.eigh``); real, M-orthonormal shapes. Natural frequencies in Hz.
- :func:`damped_modes`: the quadratic eigenproblem through the first-order state matrix
  ``A`` (``scipy.linalg.eig``): poles ``lam = -xi w_n +/- i w_n sqrt(1 - xi^2)`` give
  ``w_n = |lam|`` and ``xi = -Re(lam) / |lam|``; complex shapes are the displacement part
  of the eigenvectors. Overdamped (real) poles are reported one by one with ``xi = 1``;
  zero poles are rigid-body modes.

Each mode lists its dominant DOFs by kinetic-energy share ``M_ii |phi_i|^2 / sum``, which
is unit-consistent across translations, rotations and modal coordinates.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from analysis.elements import AssembledModel

#: poles with |lam| below this (rad/s) are rigid-body (zero-frequency) modes; a rigid mode is a
#: defective double pole, which floating point splits by about sqrt(eps * |A|)
RIGID_TOLERANCE_RAD_S = 1e-4


@dataclass(frozen=True)
class Mode:
    """One mode: ``frequency_hz`` undamped natural frequency ``|lam| / 2 pi``;
    ``damped_frequency_hz`` ``Im(lam) / 2 pi``; ``damping_ratio``; ``shape`` (n_dof,) complex,
    scaled so that the largest-energy component is real and 1; ``dominant`` tuple of
    (dof name, kinetic-energy share) with shares summing to 1, largest first; ``kind``
    "oscillatory", "overdamped" or "rigid"."""

    frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float
    shape: np.ndarray
    dominant: tuple[tuple[str, float], ...]
    kind: str = "oscillatory"

    def as_dict(self, n_dominant: int = 3) -> dict:
        return {
            "frequency_hz": self.frequency_hz,
            "damped_frequency_hz": self.damped_frequency_hz,
            "damping_ratio": self.damping_ratio,
            "kind": self.kind,
            "dominant_dofs": [{"dof": d, "energy_share": s} for d, s in self.dominant[:n_dominant]],
        }


def _energy_shares(shape: np.ndarray, mass_diag: np.ndarray, dofs: list[str]) -> tuple[tuple[str, float], ...]:
    e = mass_diag * np.abs(shape) ** 2
    total = e.sum()
    share = e / total if total > 0 else e
    order = np.argsort(-share)
    return tuple((dofs[i], float(share[i])) for i in order)


def _normalise(shape: np.ndarray, mass_diag: np.ndarray) -> np.ndarray:
    i = int(np.argmax(mass_diag * np.abs(shape) ** 2))
    return shape / shape[i]


def undamped_modes(model: AssembledModel) -> tuple[np.ndarray, np.ndarray]:
    """Undamped natural frequencies (n_dof,) in Hz, ascending, and M-orthonormal shapes (n_dof, n_dof),
    one mode per column. Tiny negative eigenvalues of rigid modes are clipped to 0."""
    w2, phi = scipy.linalg.eigh(model.K, model.M)
    w2 = np.where(np.abs(w2) < RIGID_TOLERANCE_RAD_S**2, 0.0, w2)
    if np.any(w2 < 0):
        raise ValueError("stiffness matrix is not positive semi-definite")
    return np.sqrt(w2) / (2 * np.pi), phi


def natural_frequencies_hz(model: AssembledModel) -> np.ndarray:
    """Undamped natural frequencies (n_dof,) in Hz, ascending (rigid modes are 0)."""
    return undamped_modes(model)[0]


def undamped_mode_list(model: AssembledModel) -> list[Mode]:
    """The undamped modes as :class:`Mode` objects (damping ratio 0)."""
    f, phi = undamped_modes(model)
    md = np.diag(model.M)
    out = []
    for j in range(len(f)):
        shape = _normalise(phi[:, j].astype(complex), md)
        out.append(Mode(float(f[j]), float(f[j]), 0.0, shape, _energy_shares(shape, md, model.dofs),
                        "rigid" if f[j] == 0 else "oscillatory"))
    return out


def damped_modes(model: AssembledModel) -> list[Mode]:
    """Modes of the damped model from the state matrix, sorted by natural frequency.

    Complex-conjugate pole pairs give one mode each (the pole with ``Im > 0``); real poles
    give one "overdamped" (or "rigid" at 0) entry each. Returns ``2 n_dof - n_complex_pairs``
    entries in general (n_dof for an underdamped model without rigid modes).
    """
    A, _ = model.state_space()
    n = len(model.dofs)
    lam, V = scipy.linalg.eig(A)
    md = np.diag(model.M)
    scale = max(1.0, float(np.max(np.abs(lam))))
    modes = []
    for j in range(2 * n):
        lj = lam[j]
        shape = V[:n, j]
        if abs(lj) < RIGID_TOLERANCE_RAD_S:
            kind, fn, fd, xi = "rigid", 0.0, 0.0, 0.0
        elif abs(lj.imag) <= 1e-9 * scale:
            kind, fn, fd, xi = "overdamped", abs(lj.real) / (2 * np.pi), 0.0, 1.0
        elif lj.imag > 0:
            kind, fn = "oscillatory", abs(lj) / (2 * np.pi)
            fd, xi = lj.imag / (2 * np.pi), -lj.real / abs(lj)
        else:
            continue
        if not np.any(np.abs(shape) > 0):
            continue
        shape = _normalise(shape, md)
        modes.append(Mode(float(fn), float(fd), float(xi), shape, _energy_shares(shape, md, model.dofs), kind))
    rigid = [m for m in modes if m.kind == "rigid"]
    others = [m for m in modes if m.kind != "rigid"]
    # a rigid-body mode gives a double zero pole: report it once per independent shape
    kept_rigid: list[Mode] = []
    for m in rigid:
        if all(abs(np.vdot(k.shape, m.shape)) / (np.linalg.norm(k.shape) * np.linalg.norm(m.shape)) < 0.999
               for k in kept_rigid):
            kept_rigid.append(m)
    return kept_rigid + sorted(others, key=lambda m: m.frequency_hz)


def mode_table(modes: list[Mode], n_dominant: int = 3) -> list[dict]:
    """JSON-ready list of the modes (frequency, damping, kind, dominant DOFs)."""
    return [m.as_dict(n_dominant) for m in modes]
