"""Element assembly: every matrix of every model is built here.

A model is a list of named degrees of freedom (DOFs) and a list of elements.
Each element has an elongation that is a linear function of the DOFs and of
the prescribed input displacements::

    delta = a . x  -  b . u          a: (n_dof,)   b: (n_input,)

and contributes ``k * delta`` (spring) and ``c * d(delta)/dt`` (damper).
Virtual work gives

    K  = sum k a a^T          C  = sum c a a^T            (symmetric by construction)
    Ku = sum k a b^T          Cu = sum c a b^T            (input coupling)

so that ``M x'' + C x' + K x = Ku u + Cu u' + Bf f`` where ``f`` are external
forces applied along force directions (``Bf``: (n_dof, n_force)).
A modal coordinate is an element with ``a = e_q`` and stiffness
``m_modal * omega^2`` (a "ground" spring on that coordinate).

Adding an element to a model is one line: ``model.spring("secondary front",
{"z_c": 1, "z_bf": -1}, k=..., c=...)``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np


@dataclass(frozen=True)
class Element:
    """One spring/damper: elongation ``delta = a.x - b.u`` (m or rad)."""

    name: str
    a: np.ndarray  # (n_dof,)
    b: np.ndarray  # (n_input,)
    stiffness: float  # N/m (or N*m/rad for rotational coordinates)
    damping: float = 0.0  # N*s/m


@dataclass
class ModelBuilder:
    """Collects DOFs, masses, elements, input and force directions, then assembles.

    ``dofs``: ordered DOF names; ``inputs``: names of prescribed displacements
    (track inputs); ``forces``: names of external force inputs.
    """

    dofs: list[str]
    inputs: list[str] = field(default_factory=list)
    forces: list[str] = field(default_factory=list)
    masses: dict[str, float] = field(default_factory=dict)
    elements: list[Element] = field(default_factory=list)
    force_directions: dict[str, dict[str, float]] = field(default_factory=dict)

    def index(self, dof: str) -> int:
        try:
            return self.dofs.index(dof)
        except ValueError:
            raise KeyError(f"unknown degree of freedom {dof!r}; known: {self.dofs}") from None

    def vector(self, coefficients: Mapping[str, float]) -> np.ndarray:
        """Row vector over the DOFs from ``{dof name: coefficient}``; shape (n_dof,)."""
        a = np.zeros(len(self.dofs))
        for name, value in coefficients.items():
            a[self.index(name)] += value
        return a

    def mass(self, dof: str, value: float) -> None:
        """Diagonal mass (kg) or inertia (kg m^2) or modal mass of one DOF."""
        self.index(dof)
        self.masses[dof] = float(value)

    def spring(self, name: str, a: Mapping[str, float], k: float, c: float = 0.0,
               b: Mapping[str, float] | None = None) -> Element:
        """Add an element with elongation ``a.x - b.u``; returns it."""
        bvec = np.zeros(len(self.inputs))
        for inp, value in (b or {}).items():
            if inp not in self.inputs:
                raise KeyError(f"unknown input {inp!r}; known: {self.inputs}")
            bvec[self.inputs.index(inp)] += value
        element = Element(name, self.vector(a), bvec, float(k), float(c))
        self.elements.append(element)
        return element

    def modal(self, dof: str, modal_mass: float, frequency_hz: float, damping_ratio: float) -> None:
        """A modal coordinate: mass ``m``, stiffness ``m w^2``, damping ``2 xi w m``."""
        omega = 2 * np.pi * frequency_hz
        self.mass(dof, modal_mass)
        self.spring(f"modal {dof}", {dof: 1.0}, modal_mass * omega**2, 2 * damping_ratio * omega * modal_mass)

    def force(self, name: str, direction: Mapping[str, float]) -> None:
        """An external force input acting along ``direction`` (generalised force = f * a)."""
        self.forces.append(name)
        self.force_directions[name] = dict(direction)

    def assemble(self) -> "AssembledModel":
        n = len(self.dofs)
        missing = [d for d in self.dofs if d not in self.masses]
        if missing:
            raise ValueError(f"no mass given for degrees of freedom {missing}")
        M = np.diag([self.masses[d] for d in self.dofs])
        K = np.zeros((n, n))
        C = np.zeros((n, n))
        Ku = np.zeros((n, len(self.inputs)))
        Cu = np.zeros((n, len(self.inputs)))
        for e in self.elements:
            K += e.stiffness * np.outer(e.a, e.a)
            C += e.damping * np.outer(e.a, e.a)
            Ku += e.stiffness * np.outer(e.a, e.b)
            Cu += e.damping * np.outer(e.a, e.b)
        Bf = np.zeros((n, len(self.forces)))
        for j, name in enumerate(self.forces):
            Bf[:, j] = self.vector(self.force_directions[name])
        return AssembledModel(list(self.dofs), list(self.inputs), list(self.forces), M, C, K, Ku, Cu, Bf,
                              tuple(self.elements))


@dataclass(frozen=True)
class AssembledModel:
    """Assembled second-order model ``M x'' + C x' + K x = Ku u + Cu u' + Bf f``.

    Shapes: M, C, K (n_dof, n_dof); Ku, Cu (n_dof, n_input); Bf (n_dof, n_force).
    """

    dofs: list[str]
    inputs: list[str]
    forces: list[str]
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Ku: np.ndarray
    Cu: np.ndarray
    Bf: np.ndarray
    elements: tuple[Element, ...]

    def element(self, name: str) -> Element:
        for e in self.elements:
            if e.name == name:
                return e
        raise KeyError(f"no element named {name!r}")

    def dynamic_stiffness(self, frequency_hz: np.ndarray) -> np.ndarray:
        """``K - w^2 M + i w C`` for each frequency; shape (n_f, n_dof, n_dof)."""
        w = 2 * np.pi * np.asarray(frequency_hz, dtype=float)[:, None, None]
        # the real and imaginary parts written directly, at a third of the cost: for f >= 0 the
        # same bits as ``K - w^2 M + 1j w C``, whose complex products add only signed zeros
        # (``0 C`` to the real part, ``+0`` to the imaginary part; kept, so that even -0 matches)
        Z = np.empty((w.shape[0],) + self.K.shape, dtype=complex)
        np.subtract(self.K, w**2 * self.M, out=Z.real)
        Z.real += 0.0 * self.C
        np.multiply(w, self.C, out=Z.imag)
        Z.imag += 0.0
        return Z

    def input_stiffness(self, frequency_hz: np.ndarray) -> np.ndarray:
        """``Ku + i w Cu`` for each frequency (generalised force per unit input displacement);
        shape (n_f, n_dof, n_input). Written part by part as :meth:`dynamic_stiffness` (the same
        bits as the complex expression for f >= 0)."""
        w = 2 * np.pi * np.asarray(frequency_hz, dtype=float)[:, None, None]
        G = np.empty((w.shape[0],) + self.Ku.shape, dtype=complex)
        G.real = self.Ku + 0.0 * self.Cu
        np.multiply(w, self.Cu, out=G.imag)
        G.imag += 0.0
        return G

    def receptance(self, frequency_hz: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Displacement response per unit input: solve ``Z(f) X = rhs(f)``.

        ``rhs``: (n_dof, n_in) or (n_f, n_dof, n_in); returns (n_f, n_dof, n_in) complex.
        """
        Z = self.dynamic_stiffness(frequency_hz)
        rhs = np.asarray(rhs)
        if rhs.ndim == 2:
            rhs = np.broadcast_to(rhs, (Z.shape[0],) + rhs.shape)
        return np.linalg.solve(Z, rhs)

    def force_receptance(self, frequency_hz: np.ndarray) -> np.ndarray:
        """DOF displacement per unit external force; (n_f, n_dof, n_force) complex (m/N)."""
        return self.receptance(frequency_hz, self.Bf)

    def input_receptance(self, frequency_hz: np.ndarray) -> np.ndarray:
        """DOF displacement per unit input displacement; (n_f, n_dof, n_input) complex."""
        return self.receptance(frequency_hz, self.input_stiffness(frequency_hz))

    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """First-order form for external forces: ``s' = A s + B f`` with ``s = [x, x']``.

        Returns A (2n, 2n) and B (2n, n_force).
        """
        n = len(self.dofs)
        Minv = np.linalg.inv(self.M)
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -Minv @ self.K
        A[n:, n:] = -Minv @ self.C
        B = np.zeros((2 * n, len(self.forces)))
        B[n:] = Minv @ self.Bf
        return A, B
