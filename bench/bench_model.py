"""[scale_model_prediction_ms] 12-DOF scale-model prediction over 4,096 frequencies.

Value: one :meth:`analysis.scale_model.ScaleModel.psd_nominal` call (the FRFs of every
output to both shaker forces via ``frf``, the bogie delay and the FRA input PSD) on the
default model (3 bending modes = 12 DOFs), 0.1 to 200 Hz. If the model grows a faster
path (``ScaleModel.prediction`` or similar), wire it in :func:`prediction_callable`.

Baseline, same run: the same prediction with a per-frequency ``numpy.linalg.solve`` of
``(K - w^2 M + i w C) X = B_f`` in a Python loop. Both results are compared.
"""
from __future__ import annotations

import numpy as np

from bench.common import best_of, met, record

KEY = "scale_model_prediction_ms"
FIGURE = "12-DOF scale-model PSD prediction over 4,096 frequencies"
TARGET_MS = 20.0
N_FREQUENCIES = 4096


def prediction_callable(model, f, z0_psd, delay_s):
    """The fastest prediction the model offers (the one the live view overlays)."""
    return lambda: model.psd_nominal(f, z0_psd, delay_s)


def loop_prediction(model, f: np.ndarray, z0_psd: np.ndarray, delay_s: float) -> np.ndarray:
    """Per-frequency reference: (n_f, n_out) PSD."""
    am = model.model
    names = list(model.outputs)
    rows = np.array([model.outputs[n].row for n in names])
    accel = np.array([model.outputs[n].quantity == "acceleration" for n in names])
    out = np.empty((len(f), len(names)))
    for i, fi in enumerate(f):
        w = 2 * np.pi * fi
        X = np.linalg.solve(am.K - w**2 * am.M + 1j * w * am.C, am.Bf)  # (n_dof, 2)
        H = rows @ X
        H[accel] *= -w**2
        combined = H[:, 0] + H[:, 1] * np.exp(-2j * np.pi * fi * delay_s)
        out[i] = np.abs(combined) ** 2 * model.force_per_metre**2 * z0_psd[i]
    return out


def run(quick: bool = False) -> list[dict]:
    from analysis.scale_model import ScaleModel
    from signals.drive import ExcitationSpec

    model = ScaleModel()
    n_dof = len(model.model.dofs)
    spec = ExcitationSpec(force_per_metre_n_per_m=model.force_per_metre)
    f = np.linspace(0.1, 200.0, N_FREQUENCIES)
    z0 = spec.z0_psd_model(f)
    fast = prediction_callable(model, f, z0, spec.delay_s)
    ref = loop_prediction(model, f, z0, spec.delay_s)
    rel_diff = float(np.max(np.abs(fast() - ref) / np.maximum(np.abs(ref), 1e-300)))
    repeats = 5 if quick else 20
    t_fast = best_of(fast, repeats, min_total_s=0.2 if quick else 1.0)
    t_loop = best_of(lambda: loop_prediction(model, f, z0, spec.delay_s), 2 if quick else 5)
    ms, loop_ms = t_fast * 1e3, t_loop * 1e3
    notes = (f"{n_dof} DOFs, {len(model.outputs)} outputs x 2 shaker inputs, {N_FREQUENCIES} frequencies 0.1-200 Hz; "
             f"best of >= {repeats}; results agree to {rel_diff:.1e} (relative)")
    return [record(KEY, FIGURE, ms, "ms", "per-frequency numpy.linalg.solve loop", loop_ms, "ms", loop_ms / ms,
                   "speed-up over the baseline", f"<= {TARGET_MS:g} ms", met(ms, "<=", TARGET_MS), notes, quick,
                   n_dof=n_dof, n_outputs=len(model.outputs), n_frequencies=N_FREQUENCIES,
                   results_relative_difference=rel_diff)]
