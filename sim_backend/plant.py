"""Exact zero-order-hold simulation of a linear state space, block by block.

``s' = A s + B u``, ``y = C s + D u`` with ``u`` held constant over each sample (what a
D/A converter does). The discrete system ``s[k+1] = Ad s[k] + Bd u[k]`` (``Ad = e^{A dt}``,
``Bd = int_0^dt e^{A t} dt B``, both from one matrix exponential of the augmented matrix,
:func:`zoh_discretise`) is diagonalised
(``Ad = V diag(lam) V^-1``); one modal coordinate of each conjugate pair is kept. The
modal recursion ``z[k+1] = lam z[k] + d[k]`` is evaluated exactly in chunks of ``L``
samples: inside a chunk ``z[cL+k] = lam^k s_c + sum_{j<k} lam^(k-1-j) d[cL+j]`` (a
precomputed lower-triangular Toeplitz product for all modes at once) and the chunk start
states follow from the chain ``s_{c+1} = lam^L s_c + t_c`` (``t_c = sum_j lam^(L-1-j) d[cL+j]``,
the chunk's zero-start response one step past its end) in closed form,
``s_c = lam^(cL) s_0 + sum_{i<c} lam^((c-1-i)L) t_i`` (a second, small Toeplitz product). So a
block costs a few array products, not a Python loop per sample or per chunk. The state is
kept between blocks.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

CHUNK = 32


def zoh_discretise(A: np.ndarray, B: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation: ``(Ad (n, n), Bd (n, m))`` for ``A`` (n, n), ``B`` (n, m).

    ``expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]`` (the input held over the step is a state with
    zero derivative), so one matrix exponential gives both; ``C`` and ``D`` are unchanged by a ZOH.
    Kept free of ``scipy.signal`` (over a second to import) so that a session does not load it."""
    A, B = np.atleast_2d(np.asarray(A, dtype=float)), np.asarray(B, dtype=float).reshape(len(A), -1)
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = A, B
    em = scipy.linalg.expm(aug * float(dt_s))
    return em[:n, :n], em[:n, n:]


class ZohPlant:
    """Block-wise exact ZOH simulation. Shapes: A (n, n), B (n, m), C (p, n), D (p, m)."""

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt_s: float):
        self.dt_s = float(dt_s)
        Ad, Bd = zoh_discretise(A, B, self.dt_s)
        Cd, Dd = np.asarray(C, dtype=float), np.asarray(D, dtype=float)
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
        k = np.arange(CHUNK)
        self._pow = self.lam[:, None] ** k[None, :]  # (m, L): lam^k
        diff = k[None, :] - 1 - k[:, None]  # (L_j, L_k): k - 1 - j
        # transposed Toeplitz, (m, L_j, L_k): lam^(k-1-j) for j < k, so that (chunks, L_j) @ it -> (chunks, L_k)
        self._toeplitz_t = np.ascontiguousarray(
            np.where(diff[None] >= 0, self.lam[:, None, None] ** np.maximum(diff, 0)[None], 0))
        self._lam_l = self.lam**CHUNK
        self._chains: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # chunks per block -> _chain(chunks)

    @property
    def state(self) -> np.ndarray:
        """Physical state ``s`` at the start of the next block, shape (n,)."""
        return (self._V @ self.z).real

    def reset(self) -> None:
        self.z[:] = 0

    def _chain(self, n_chunks: int) -> tuple[np.ndarray, np.ndarray]:
        """``(lam^(cL) (m, C), lam^((c-1-i)L) for i < c, else 0 (m, C_i, C_c))`` for C chunks."""
        got = self._chains.get(n_chunks)
        if got is None:
            c = np.arange(n_chunks)
            lag = c[None, :] - 1 - c[:, None]  # (C_i, C_c): c - 1 - i
            got = (self._lam_l[:, None] ** c[None, :],
                   np.where(lag[None] >= 0, self._lam_l[:, None, None] ** np.maximum(lag, 0)[None], 0))
            self._chains = {n_chunks: got} if len(self._chains) > 4 else {**self._chains, n_chunks: got}
        return got

    def step_block(self, u: np.ndarray) -> np.ndarray:
        """Advance over ``u`` (n_samples, m); returns y (n_samples, p) at the same instants.

        ``y[k] = C s[k] + D u[k]`` where ``s[0]`` is the state carried from the previous block.
        """
        u = np.asarray(u, dtype=float)
        n = u.shape[0]
        if n == 0:
            return np.zeros((0, self.D.shape[0]))
        m = self.lam.size
        n_chunks = n // CHUNK + 1  # states z[0..n] are needed (z[n] starts the next block)
        d = np.zeros((m, n_chunks * CHUNK), dtype=complex)
        d[:, :n] = self.Bm @ u.T  # modal forcing d[k], (m, n)
        d = d.reshape(m, n_chunks, CHUNK)
        zs = np.matmul(d, self._toeplitz_t)  # (m, chunks, L): zero-start response in each chunk
        tails = self.lam[:, None] * zs[:, :, -1] + d[:, :, -1]  # (m, chunks): one step past each chunk
        powers, chain = self._chain(n_chunks)
        starts = powers * self.z[:, None] + np.matmul(tails[:, None, :], chain)[:, 0, :]  # (m, chunks)
        zs += self._pow[:, None, :] * starts[:, :, None]
        zs = zs.reshape(m, -1)
        self.z = zs[:, n].copy()
        return (self.Cm @ zs[:, :n]).real.T + u @ self.D.T
