"""The independent twin run block by block: exact ZOH of its linear part with the traction
rod's hardening force fed back as an input (see :class:`TwinPlant`)."""
from __future__ import annotations

import numpy as np

from sim_backend.independent_twin import TwinStateSpace, rod_hardening_force
from sim_backend.plant import ZohPlant


class TwinPlant:
    """The twin run block by block: exact ZOH of the linear part (:class:`ZohPlant`) with the
    rod hardening fed back as an input.

    The scheme is ``f[k] = s h(d[k])`` held over sample ``k`` (the rod deflection ``d`` has no
    feedthrough, so it is explicit sample by sample). A block (split into pieces of at most
    ``MAX_PIECE`` samples) costs one pass of the linear plant: from the saved state, with the
    previous piece's last force held, it gives outputs ``y1`` and deflections ``d1``; the piece's
    forces follow from the fixed point ``f = s h(d1 + G (f - f1))``, ``G`` the discrete impulse
    response (Markov parameters) from rod force to rod deflection as a block-Toeplitz matrix (a
    matrix product per iteration); the outputs and the next state are then corrected by
    superposition (``y = y1 + G_y (f - f1)``, modal state ``z += sum_k lam^(n-1-k) B_f df_k``).
    ``G`` and ``G_y`` are lower block-triangular (no output before its force): they are applied in
    bands of :attr:`BAND` samples, each band's rows only against the forces up to its end.
    """

    MAX_PIECE = 256
    BAND = 50  # samples per band of the block-triangular products (a band stops at its last force)

    def __init__(self, ss: TwinStateSpace, dt_s: float, tol: float = 1e-5, max_iterations: int = 50):
        self.ss = ss
        C = np.vstack([ss.C, ss.C_rod])
        D = np.vstack([ss.D, np.zeros((2, 4))])
        self.plant = ZohPlant(ss.A, ss.B, C, D, dt_s)
        self.p = ss.C.shape[0]
        self.scale = ss.truth.rod_bush_hardening if ss.rod else 0.0
        self.tol, self.max_iterations = tol, max_iterations
        self.last_force = np.zeros(2)
        self.iterations: list[int] = []  # per piece, for the record and the tests
        self._cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def reset(self) -> None:
        self.plant.reset()
        self.last_force[:] = 0

    def markov(self, n: int) -> np.ndarray:
        """Rod force -> every output (sensors, then the two rod deflections) impulse response,
        ``h[k]`` (n, p + 2, 2): ``h[0] = D_f``, ``h[k] = C Ad^(k-1) B_f``."""
        P = self.plant
        Bf = P.Bd[:, 2:]
        h = np.zeros((n, self.p + 2, 2))
        h[0] = P.D[:, 2:]
        x = Bf.copy()
        for k in range(1, n):
            h[k] = P.Cd @ x
            x = P.Ad @ x
        return h

    def _matrices(self, n: int):
        """(G_y bands of the sensor rows, G_rod bands, state weights W (m, n)) for a piece of n
        samples; a band is ``(columns it uses, matrix (rows, columns))``, see :meth:`_apply`."""
        got = self._cache.get(n)
        if got is None:
            h = self.markov(n)
            k = np.arange(n)
            q = self.p + 2
            # block Toeplitz T[k, i, j, f] = h[k - j, i, f] (0 for j > k), as windows of h after n - 1 zero lags
            padded = np.concatenate([np.zeros((n - 1, q, 2)), h])
            T = np.lib.stride_tricks.sliding_window_view(padded, n, axis=0)[..., ::-1]  # (k, i, f, j)
            Gy = T.transpose(0, 1, 3, 2).reshape(n * q, 2 * n)  # row k q + i: output i at sample k
            sensors = (k[:, None] * q + np.arange(self.p)[None, :]).ravel()
            rod = (k[:, None] * q + self.p + np.arange(2)[None, :]).ravel()
            W = self.plant.lam[:, None] ** (n - 1 - k)[None, :]
            got = (self._bands(Gy[sensors], self.p, n), self._bands(Gy[rod], 2, n), W)
            self._cache = {n: got} if len(self._cache) > 4 else {**self._cache, n: got}
        return got

    def _bands(self, G: np.ndarray, per_sample: int, n: int) -> list[tuple[int, np.ndarray]]:
        """Split ``G`` (n per_sample, 2 n), lower block-triangular, into bands of BAND samples,
        each cut at the last force column its rows depend on."""
        return [(2 * min(n, i + self.BAND),
                 np.ascontiguousarray(G[i * per_sample:min(n, i + self.BAND) * per_sample, :2 * min(n, i + self.BAND)]))
                for i in range(0, n, self.BAND)]

    @staticmethod
    def _apply(bands: list[tuple[int, np.ndarray]], x: np.ndarray) -> np.ndarray:
        """``G @ x`` from the bands of :meth:`_bands` (the zeros above the diagonal skipped)."""
        return np.concatenate([G @ x[:cols] for cols, G in bands])

    def warm(self, n_samples: int) -> None:
        """Build the piece matrices a block of ``n_samples`` will need, ahead of the first block
        (the simulated card calls it with the first written block, before its clock starts, so a
        real-time session's first input blocks are not late)."""
        if self.scale == 0:
            return
        for i in range(0, int(n_samples), self.MAX_PIECE):
            self._matrices(min(self.MAX_PIECE, int(n_samples) - i))

    def step_block(self, volts: np.ndarray) -> np.ndarray:
        """``volts`` (n, 2) -> sensor outputs (n, p)."""
        volts = np.asarray(volts, dtype=float)
        n = volts.shape[0]
        if self.scale == 0 or n == 0:
            u = np.zeros((n, 4))
            u[:, :2] = volts
            return self.plant.step_block(u)[:, :self.p]
        return np.vstack([self._piece(volts[i:i + self.MAX_PIECE]) for i in range(0, n, self.MAX_PIECE)])

    def _piece(self, volts: np.ndarray) -> np.ndarray:
        n = volts.shape[0]
        u = np.zeros((n, 4))
        u[:, :2] = volts
        guess = np.repeat(self.last_force[None], n, axis=0)
        u[:, 2:] = guess
        y1 = self.plant.step_block(u)  # the state has advanced with the guessed forces
        d1 = y1[:, self.p:]
        Gy, Grod, W = self._matrices(n)
        force = self.scale * rod_hardening_force(d1)
        for it in range(1, self.max_iterations + 1):
            new = self.scale * rod_hardening_force(d1 + self._apply(Grod, (force - guess).ravel()).reshape(n, 2))
            change = np.max(np.abs(new - force))
            force = new
            if change <= self.tol * max(np.max(np.abs(force)), 1e-12):
                break
        self.iterations.append(it)
        df = force - guess
        y = y1[:, :self.p] + self._apply(Gy, df.ravel()).reshape(n, self.p)
        self.plant.z = self.plant.z + (W * (self.plant.Bm[:, 2:] @ df.T)).sum(axis=1)
        self.last_force = force[-1].copy()
        return y
