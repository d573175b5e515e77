"""Exact zero-order-hold simulation of a linear state space, block by block.

``s' = A s + B u``, ``y = C s + D u`` with ``u`` held constant over each sample (what a
D/A converter does). The discrete system ``s[k+1] = Ad s[k] + Bd u[k]`` (``Ad = e^{A dt}``,
``Bd = int_0^dt e^{A t} dt B``, from ``scipy.signal.cont2discrete``) is diagonalised
(``Ad = V diag(lam) V^-1``) and each modal coordinate is advanced by ``scipy.signal.lfilter``
on the whole block, so a block costs a few C loops, not a Python loop per sample. The
state is kept between blocks.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.signal


class ZohPlant:
    """Block-wise exact ZOH simulation. Shapes: A (n, n), B (n, m), C (p, n), D (p, m)."""

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt_s: float):
        self.dt_s = float(dt_s)
        Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), self.dt_s, method="zoh")
        lam, V = scipy.linalg.eig(Ad)
        cond = np.linalg.cond(V)
        if not np.isfinite(cond) or cond > 1e10:
            raise ValueError(f"state matrix is defective or ill-conditioned (cond(V) = {cond:.3g}); "
                             "remove disconnected degrees of freedom first")
        Vinv = np.linalg.inv(V)
        # Conjugate pairs contribute conjugate terms: keep one of each pair (weight 2) and the
        # real eigenvalues (weight 1), halving the work. y = Re(sum_i w_i Cm_i z_i).
        real = np.abs(lam.imag) <= 1e-12 * np.maximum(np.abs(lam), 1e-300)
        upper = lam.imag > 0
        if np.count_nonzero(upper) != np.count_nonzero((~real) & (lam.imag < 0)):
            raise ValueError("eigenvalues of the discrete state matrix are not in conjugate pairs")
        keep = real | upper
        weight = np.where(real, 1.0, 2.0)[keep]
        self.lam = lam[keep]
        self.Bm = (Vinv @ Bd)[keep]  # (n_kept, m) modal input
        self.Cm = (Cd @ V)[:, keep] * weight  # (p, n_kept) modal output, pair weight folded in
        self.D = np.asarray(Dd, dtype=float)
        self.Ad, self.Bd, self.Cd = Ad, Bd, Cd
        self._V = V[:, keep] * weight
        self.z = np.zeros(self.lam.size, dtype=complex)  # kept modal states at the start of the next block
        self._a = [np.array([1.0, -l]) for l in self.lam]

    @property
    def state(self) -> np.ndarray:
        """Physical state ``s`` at the start of the next block, shape (n,)."""
        return (self._V @ self.z).real

    def reset(self) -> None:
        self.z[:] = 0

    def step_block(self, u: np.ndarray) -> np.ndarray:
        """Advance over ``u`` (n_samples, m); returns y (n_samples, p) at the same instants.

        ``y[k] = C s[k] + D u[k]`` where ``s[0]`` is the state carried from the previous block.
        """
        u = np.asarray(u, dtype=float)
        n = u.shape[0]
        if n == 0:
            return np.zeros((0, self.D.shape[0]))
        drive = u @ self.Bm.T  # (n, n_modes) complex modal forcing
        zs = np.empty((n, self.lam.size), dtype=complex)
        for i in range(self.lam.size):
            # z[k] = lam z[k-1] + drive[k-1]; z[0] = carried state
            zi = np.array([self.lam[i] * self.z[i]])
            x = np.concatenate(([self.z[i]], scipy.signal.lfilter([1.0], self._a[i], drive[:-1, i], zi=zi)[0])) \
                if n > 1 else np.array([self.z[i]])
            zs[:, i] = x
            self.z[i] = self.lam[i] * x[-1] + drive[-1, i]
        return (zs @ self.Cm.T).real + u @ self.D.T
