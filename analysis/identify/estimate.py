"""One identification: fits per rod attachment, the choice between them, estimates with
uncertainty and identifiability, the fit error before and after (the ``identify.json`` body).

:func:`identify` returns a JSON-safe dict plus the identified ``values`` (every name: the
determined estimates, the nominal value where the data cannot tell) for the model file.
"""
from __future__ import annotations

import numpy as np

from analysis.identify import fit as F
from analysis.identify import parameters as P
from analysis.identify.rod_law import equivalent_linear_stiffness

ROD = "traction_rod_k_n_per_m"
BUSH = "rod_bush_hardening"
#: what the rod value means, with and without the bush's inputs (the rod deflections)
MEANING_SMALL_AMPLITUDE = ("small-amplitude stiffness k_t of one rod: the rod force is k_t d + s h(d) with h the "
                           "hardening part of Table 1's law at model scale and s = rod_bush_hardening, fitted with "
                           "the measured rod deflections; traction_rod_k_eq_n_per_m is its equivalent linear "
                           "stiffness at the session's deflection")
MEANING_EQUIVALENT = ("equivalent linear stiffness at the session's rod amplitude, not the small-amplitude one: "
                      "{why}, so a nonlinear bush's hardening is folded into it (record rod_front_deflection and "
                      "rod_rear_deflection to fit it apart)")

#: a rod attachment is chosen only when the other one costs this much more (chi-square units x s^2)
ATTACHMENT_MIN_DELTA_CHI2 = 9.0
MIN_BOOTSTRAP_FOR_CI = 20


def _seen(J: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(J, axis=0)
    return norms > F.MIN_COLUMN_NORM * max(norms.max(), 1e-300)


def identify(datasets: list[F.FrfData], names: tuple[str, ...], attachments=P.ATTACHMENTS, fixed: dict | None = None,
             n_bootstrap: int = 30, seed: int = 0, progress=None) -> dict:
    """Fit ``names`` to ``datasets`` jointly for each rod attachment; see the module docstring.

    ``progress(stage: str, done: int, total: int)`` is called per stage (may be None).
    """
    say = progress or (lambda *a: None)
    fixed = dict(fixed or {})
    rod_data = [d for d in datasets if d.traction_rod]
    has_inputs = bool(rod_data) and all(d.rod_inputs for d in rod_data)
    with_bush = has_inputs and (BUSH in names or BUSH in fixed)
    bush_note = None
    if not with_bush:  # the linear fit: no session brings the bush's inputs (a mix would model some without it)
        note = ("rod_bush_hardening neither fitted nor fixed" if has_inputs
                else "the rod deflections are missing in some sessions with the rods")
        datasets = [F.without_rod_inputs(d, note) for d in datasets]
        rod_data = [d for d in datasets if d.traction_rod]
    if not has_inputs and BUSH in names:  # nothing in the data depends on it: not fitted, named undetermined
        names = tuple(n for n in names if n != BUSH)
        bush_note = "; ".join(sorted({d.rod_note for d in datasets if d.rod_note})) or "no rod inputs"
    fits = {}
    for k, att in enumerate(attachments):
        say(f"fit (rod attachment {att})", k, len(attachments))
        fits[att] = F.fit_one(datasets, names, att, fixed)
    say("fit", len(attachments), len(attachments))
    best = min(fits, key=lambda a: fits[a].cost)
    fr = fits[best]
    cov, seen, s2 = F.covariance(fr)
    costs = {a: fits[a].cost for a in fits}
    others = [costs[a] for a in costs if a != best]
    delta = (min(others) - costs[best]) / max(s2, 1e-12) if others else None
    attachment_determined = bool(delta is not None and delta >= ATTACHMENT_MIN_DELTA_CHI2)

    boot = None
    if n_bootstrap > 0:
        boot = F.bootstrap(fr, n_bootstrap, seed, progress=lambda i, n: say("bootstrap over Welch segments", i, n))
    p_hat = fr.problem.p0 * np.exp(fr.theta)
    estimates, values = {}, {**P.nominal_values(datasets[0].model_options), **fixed}
    for i, name in enumerate(names):
        rel = float(np.sqrt(cov[i, i])) if seen[i] and np.isfinite(cov[i, i]) else None
        rel_boot = float(np.std(boot[:, i], ddof=1)) if boot is not None and boot.shape[0] > 1 else None
        reasons = []
        if not seen[i]:
            reasons.append("the data do not depend on it (Jacobian column ~0)")
        if rel is not None and rel > F.MAX_RELATIVE_STDERR:
            reasons.append(f"relative standard error {rel:.2g} > {F.MAX_RELATIVE_STDERR}")
        if rel_boot is not None and rel_boot > F.MAX_RELATIVE_STDERR:
            reasons.append(f"bootstrap relative spread {rel_boot:.2g} > {F.MAX_RELATIVE_STDERR}")
        if fr.at_bound[i]:
            reasons.append("stuck at a search bound")
        determined = not reasons
        nominal_value = 0.0 if name in P.SHAKER_NAMES or name in P.ROD_NAMES else float(fr.problem.nominal[name])
        entry = {"determined": determined, "nominal": nominal_value, "value": None,
                 "stderr": None, "ci95": None, "relative_stderr": rel, "stderr_bootstrap": None}
        if determined:
            v = float(p_hat[i])
            entry["value"] = v
            entry["stderr"] = v * rel
            if boot is not None and boot.shape[0] >= MIN_BOOTSTRAP_FOR_CI:
                # the replicates' spread about their median, placed about the estimate: resampled
                # segments (duplicates average less) shift the replicates' centre; the shift is reported
                dev = boot[:, i] - np.median(boot[:, i])
                entry["ci95"] = [v * float(np.exp(np.percentile(dev, 2.5))), v * float(np.exp(np.percentile(dev, 97.5)))]
                entry["ci95_method"] = "bootstrap percentile about the estimate"
                entry["bootstrap_shift_relative"] = float(np.expm1(np.median(boot[:, i]) - fr.theta[i]))
            else:
                entry["ci95"] = [v * float(np.exp(-1.96 * rel)), v * float(np.exp(1.96 * rel))]
                entry["ci95_method"] = "Jacobian, log-normal"
            if rel_boot is not None:
                entry["stderr_bootstrap"] = v * rel_boot
            values[name] = v
        else:
            entry["reason"] = "; ".join(reasons)
        estimates[name] = entry
    if bush_note is not None:
        estimates[BUSH] = {"determined": False, "nominal": 0.0, "value": None, "stderr": None, "ci95": None,
                           "relative_stderr": None, "stderr_bootstrap": None,
                           "reason": f"not fitted: the data have no rod inputs ({bush_note})"}
    if ROD in estimates:
        why = "; ".join(sorted({d.rod_note for d in rod_data if d.rod_note})) or "no rod inputs"
        estimates[ROD]["meaning"] = MEANING_SMALL_AMPLITUDE if with_bush else MEANING_EQUIVALENT.format(why=why)
        if with_bush:
            estimates["traction_rod_k_eq_n_per_m"] = _k_eq_entry(names, estimates, values, cov, rod_data)
    estimates["rod_attachment"] = {"value": best if attachment_determined else None,
                                   "determined": attachment_determined, "stderr": None, "ci95": None,
                                   "cost": costs, "delta_chi2": delta,
                                   **({} if attachment_determined else
                                      {"reason": "the alternatives fit equally well" if len(costs) > 1
                                       else "only one alternative fitted"})}
    values["rod_attachment"] = best

    det = [i for i, n in enumerate(names) if estimates[n]["determined"]]
    corr = F.correlation(cov)
    matrix = [[(float(corr[i, j]) if (i in det and j in det) else None) for j in range(len(names))]
              for i in range(len(names))]
    nominal = P.nominal_values(datasets[0].recorded_options or datasets[0].model_options)  # the model before
    before = F.error_db(fr.problem, nominal, recorded=True)
    after = F.error_db(fr.problem, values)
    result = {
        "estimates": estimates,
        "correlation": {"names": list(names), "matrix": matrix,
                        "note": "of the log-parameters, from the Jacobian at the optimum; null where undetermined"},
        "fit_error_db": {"before": before["mean"], "after": after["mean"], "band_hz": list(F.ERROR_BAND_HZ),
                         "measure": f"mean |20 log10 |T_model/T_measured|| over bins with coherence >= "
                                    f"{F.MIN_ERROR_COHERENCE}",
                         "per_channel_before": before["per_channel"], "per_channel_after": after["per_channel"]},
        "fit": {"cost_chi2": fr.cost, "n_residuals": fr.n_residuals, "reduced_chi2": s2,
                "n_evaluations": sum(f.n_eval for f in fits.values()), "attachment_fitted": best,
                "fitted": list(names), "fixed": fixed, "bootstrap_replicates": int(n_bootstrap),
                "sessions": [{"name": d.name, "traction_rod": d.traction_rod, "rod_inputs": d.rod_inputs,
                              "outputs": d.outputs,
                              "references": [("front", "rear", "rod_front_h", "rod_rear_h")[j] for j in d.references], "n_segments": int(d.X.shape[0]),
                              "band_hz": [float(d.f[0]), float(d.f[-1])], "n_bins": int(d.f.size)}
                             for d in datasets]},
    }
    return {"json": result, "values": values, "fit": fr, "nominal": nominal}


def _k_eq_entry(names, estimates, values, cov, rod_data) -> dict:
    """The derived equivalent linear stiffness at the sessions' measured rod deflections (both rods
    of every session with the rods pooled), with its Jacobian standard error."""
    moments = [m for d in rod_data for m in d.rod_moments]
    k_t, s = float(values[ROD]), float(values.get(BUSH, 0.0))
    k_eq = equivalent_linear_stiffness(k_t, s, moments)
    per_rod = {f"{d.name}:{side}": {"rms_deflection_m": m.rms_m,
                                    "k_eq_n_per_m": equivalent_linear_stiffness(k_t, s, [m])}
               for d in rod_data for side, m in zip(("front", "rear"), d.rod_moments)}
    entry = {"value": None, "stderr": None, "ci95": None, "determined": False, "derived": True,
             "meaning": "k_t + s E[h(d) d] / E[d^2] over the measured rod deflections (both rods): the linear rod "
                        "that explains the sessions at their amplitude (what a fit without the rod deflections "
                        "returns)", "per_rod": per_rod}
    if not (estimates[ROD]["determined"] and estimates.get(BUSH, {}).get("determined", BUSH not in names)):
        entry["reason"] = "the rod stiffness or the bush hardening is undetermined"
        return entry
    grad = np.zeros(len(names))  # d k_eq / d log p
    grad[names.index(ROD)] = k_t
    if BUSH in names:
        grad[names.index(BUSH)] = k_eq - k_t
    var = float(grad @ np.nan_to_num(cov) @ grad)
    rel = np.sqrt(max(var, 0.0)) / k_eq
    entry.update({"value": k_eq, "stderr": k_eq * rel, "determined": True, "relative_stderr": rel,
                  "ci95": [k_eq * float(np.exp(-1.96 * rel)), k_eq * float(np.exp(1.96 * rel))],
                  "ci95_method": "Jacobian, log-normal"})
    return entry
