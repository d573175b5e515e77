"""The full-scale consequence of an identification: the identified rod and suspension mapped
back by similitude and the full-scale ride comfort recomputed with the full-scale model.

Each identified value changes its full-scale counterpart by the same ratio it changed in the
scale model (``full = full_nominal * identified / nominal``). Where the nominal scale value is
the similitude image of Table A-1 this is the similitude law itself (``x phi^3`` for stiffness,
damping and mass, frequencies and damping ratios unchanged); the primary stiffness is the
exception (the rig has Table 2's 1339 N/m, five times Table A-1 scaled), so its ratio is applied
to Table A-1's value and the plain similitude image is reported beside it.
a_w: :mod:`analysis.equivalent_linearisation` with a linear rod of the mapped stiffness, at the
carbody centre, for the nominal and the mapped parameter sets.

With the bush identified (``rod_bush_hardening`` = ``s``), the identified rod is the
small-amplitude stiffness and the full-scale rod is ``k_t D + s (F(D) - k1 D)``
(:class:`analysis.identify.rod_law.BushRodLaw`: the mapped small-amplitude stiffness plus ``s``
times Table 1's hardening at full scale, the same law the scale model's bush has at model
scale), linearised at the full-scale rod deflection by the equivalent linearisation; without
it the rod is linear (the identified value then is an equivalent stiffness at the rig's amplitude).
"""
from __future__ import annotations

from dataclasses import replace

from analysis.equivalent_linearisation import RodLaw, evaluate, open_loop
from analysis.fullscale_model import FullScaleModel, FullScaleOptions
from analysis.identify.rod_law import BushRodLaw
from analysis.parameters import FULL_SCALE, VehicleParameters

#: scale-model name -> (full-scale field, index into a tuple field or None)
FIELDS = {
    "primary_kz_n_per_m": ("k_zp", None), "primary_cz_n_s_per_m": ("c_zp", None),
    "primary_kx_n_per_m": ("k_xp", None),
    "secondary_kz_n_per_m": ("k_zs", None), "secondary_cz_n_s_per_m": ("c_zs", None),
    "bending_1_hz": ("f_bending_hz", 0), "bending_2_hz": ("f_bending_hz", 1),
    "bending_1_damping": ("xi_bending", 0), "bending_2_damping": ("xi_bending", 1),
    "carbody_mass_kg": ("m_c", None), "bogie_mass_kg": ("m_b", None),
}


def mapped_parameters(identified: dict, nominal: dict, length_scale: float,
                      full: VehicleParameters = FULL_SCALE) -> tuple[VehicleParameters, float, dict]:
    """``(full-scale parameters, full-scale rod stiffness N/m, table)``; ``table`` per name:
    ratio, full-scale nominal and mapped values (and the plain similitude image)."""
    changes, table = {}, {}
    for name, (fld, idx) in FIELDS.items():
        if name not in identified:
            continue
        ratio = identified[name] / nominal[name]
        base = getattr(full, fld)
        if idx is None:
            changes[fld] = base * ratio
            old, new = base, base * ratio
        else:
            seq = list(changes.get(fld, base))
            old = seq[idx]
            seq[idx] = old * ratio
            changes[fld] = tuple(seq)
            new = seq[idx]
        entry = {"full_scale_field": fld, "ratio_to_nominal": ratio, "full_scale_nominal": old, "full_scale": new}
        if name == "primary_kz_n_per_m":
            entry["similitude_image_per_axle_box"] = identified[name] * length_scale**3 / 4
        table[name] = entry
    if "m_c" in changes:
        changes["J_cy"] = full.J_cy * changes["m_c"] / full.m_c
    if "m_b" in changes:
        changes["J_by"] = full.J_by * changes["m_b"] / full.m_b
    if identified.get("rod_attachment") in ("above", "below"):
        changes["h_tb"] = abs(full.h_tb) * (1 if identified["rod_attachment"] == "above" else -1)
    k_rod = full.k_t * identified.get("traction_rod_k_n_per_m", nominal["traction_rod_k_n_per_m"]) \
        / nominal["traction_rod_k_n_per_m"]
    table["traction_rod_k_n_per_m"] = {"full_scale_field": "k_t", "full_scale_nominal": full.k_t,
                                       "full_scale": k_rod, "ratio_to_nominal": k_rod / full.k_t}
    return replace(full, **changes), k_rod, table


def a_w_centre(params: VehicleParameters, k_rod_n_per_m: float, speed_kmh: float,
               options: FullScaleOptions = FullScaleOptions(), law=None) -> float:
    """Full-scale a_w (m/s^2) at the carbody centre with a linear rod of ``k_rod_n_per_m`` (or ``law``)."""
    return float(_evaluate(params, k_rod_n_per_m, speed_kmh, options, law).a_w["centre"])


def _evaluate(params, k_rod_n_per_m, speed_kmh, options=FullScaleOptions(), law=None):
    model = FullScaleModel(options, params)
    ol = open_loop(model, stations=("centre",))
    return evaluate(ol, model, speed_kmh, law or RodLaw("linear", stiffness=k_rod_n_per_m))


def consequence(identified: dict, nominal: dict, length_scale: float, speed_kmh: float = 300.0) -> dict:
    """JSON-safe record: the mapped parameters and a_w at ``speed_kmh``, nominal and identified
    (with ``rod_bush_hardening`` in ``identified``: the small-amplitude rod plus the scaled hardening)."""
    params, k_rod, table = mapped_parameters(identified, nominal, length_scale)
    a_nom = a_w_centre(FULL_SCALE, FULL_SCALE.k_t, speed_kmh)
    s = identified.get("rod_bush_hardening")
    out = {"speed_kmh": speed_kmh, "station": "centre", "rod_law": "linear"}
    if s is None:
        a_id = a_w_centre(params, k_rod, speed_kmh)
    else:
        ev = _evaluate(params, k_rod, speed_kmh, law=BushRodLaw(k_rod, float(s)))
        a_id = float(ev.a_w["centre"])
        out["rod_law"] = "small-amplitude stiffness + bush hardening (Table 1's shape x rod_bush_hardening)"
        out["rod_bush_hardening"] = float(s)
        out["rods"] = {side: {"k_eq_n_per_m": k, "sigma_delta_m": sd}
                       for side, k, sd in zip(("front", "rear"), ev.k_eq_n_per_m, ev.sigma_delta_m)}
        table["traction_rod_k_n_per_m"]["meaning"] = "small-amplitude stiffness (the linear term of the rod law)"
    out.update({"a_w_nominal_m_s2": a_nom, "a_w_identified_m_s2": a_id, "a_w_change_percent": 100 * (a_id / a_nom - 1),
                "parameters": table,
                "method": "full = full_nominal x identified / nominal (similitude ratio); a_w by equivalent "
                          "linearisation, FRA class 6, W_b"})
    return out
