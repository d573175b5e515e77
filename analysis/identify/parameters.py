"""The identifiable parameters of the scale model and how they map onto :class:`ScaleModel`.

Names are those of the simulated rig's truth (all model scale, SI):

| name | meaning | model field (full-scale image, ``phi`` = length scale) |
|---|---|---|
| ``traction_rod_k_n_per_m`` | one traction rod, per bogie | option ``k_t_n_per_m`` |
| ``primary_kz_n_per_m`` | primary vertical per bogie (4 axle boxes) | ``k_zp = v phi^3 / 4``, ``primary_source = "table_a1"`` |
| ``primary_cz_n_s_per_m`` | primary vertical damping per bogie | ``c_zp = v phi^3 / 4`` |
| ``primary_kx_n_per_m`` | primary longitudinal per bogie (2 wheelsets) | ``k_xp = v phi^3 / 2`` |
| ``secondary_kz_n_per_m`` | secondary vertical per bogie (2 sides) | ``k_zs = v phi^3 / 2`` |
| ``secondary_cz_n_s_per_m`` | secondary vertical damping per bogie | ``c_zs = v phi^3 / 2`` |
| ``bending_1_hz``, ``bending_2_hz`` | carbody bending frequencies | ``f_bending_hz`` |
| ``bending_1_damping``, ``bending_2_damping`` | their damping ratios | ``xi_bending`` |
| ``carbody_mass_kg``, ``bogie_mass_kg`` | masses (pitch inertias scaled with them) | ``m_c``, ``m_b`` (``J_cy``, ``J_by``) |
| ``rod_attachment`` | "above" / "below" the bogie axis (discrete) | sign of ``h_tb`` |
| ``rod_bush_hardening`` | scale ``s`` of the rod bush's hardening (Table 1's shape) | none: inputs of the fit |

The rod bush (:mod:`analysis.identify.rod_law`) is not part of the linear model: with the rod
deflections measured, its hardening forces ``-s h(d)`` along each rod are extra inputs of the
linear model (:func:`build` with ``rod_inputs``: force columns 3 and 4 along the rods' link vectors).

A mass change keeps the mass distribution: the pitch inertia changes by the same ratio.
Only the per-bogie sums are defined: both bogies get the same values.
"""
from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

from analysis.parameters import FULL_SCALE, VehicleParameters
from analysis.scale_model import ScaleModel, ScaleModelOptions

#: continuous parameters, in a fixed order
NAMES = ("traction_rod_k_n_per_m", "primary_kz_n_per_m", "primary_cz_n_s_per_m", "primary_kx_n_per_m",
         "secondary_kz_n_per_m",
         "secondary_cz_n_s_per_m", "bending_1_hz", "bending_2_hz", "bending_1_damping", "bending_2_damping",
         "carbody_mass_kg", "bogie_mass_kg")
#: properties of the rig rather than the vehicle: each shaker's moving mass (armature, stinger) and
#: suspension stiffness (flexure to the shaker body, on the ground), acting on the bogie's vertical
#: motion at its centre. The nominal model has neither (an ideal force); fitted as nuisance terms.
SHAKER_NAMES = ("shaker_moving_mass_kg", "shaker_suspension_k_n_per_m")
#: the rod bush's hardening scale (needs the rod-deflection channels; the nominal model has none)
ROD_NAMES = ("rod_bush_hardening",)
ALL_NAMES = NAMES + SHAKER_NAMES + ROD_NAMES
#: start values of the shaker and bush terms (the nominal model itself has 0)
SHAKER_START = {"shaker_moving_mass_kg": 0.01, "shaker_suspension_k_n_per_m": 20.0, "rod_bush_hardening": 0.1}
ATTACHMENTS = ("above", "below")

#: short names accepted by ``--params`` (a group expands to several parameters)
ALIASES = {
    "k_t": ("traction_rod_k_n_per_m",), "rod": ("traction_rod_k_n_per_m",),
    "primary_kz": ("primary_kz_n_per_m",), "primary_cz": ("primary_cz_n_s_per_m",),
    "primary_kx": ("primary_kx_n_per_m",),
    "secondary_kz": ("secondary_kz_n_per_m",), "secondary_cz": ("secondary_cz_n_s_per_m",),
    "bending": ("bending_1_hz", "bending_2_hz"), "damping": ("bending_1_damping", "bending_2_damping"),
    "bending_1": ("bending_1_hz",), "bending_2": ("bending_2_hz",),
    "carbody_mass": ("carbody_mass_kg",), "bogie_mass": ("bogie_mass_kg",),
    "masses": ("carbody_mass_kg", "bogie_mass_kg"),
    "shaker": SHAKER_NAMES, "shaker_mass": ("shaker_moving_mass_kg",),
    "shaker_k": ("shaker_suspension_k_n_per_m",),
    "rod_bush": ROD_NAMES, "bush": ROD_NAMES,
}
DEFAULT_PARAMS = ("k_t", "primary_kz", "primary_cz", "primary_kx", "secondary_kz", "secondary_cz", "bending", "damping",
                  "shaker", "rod_bush")
#: bending modes of the fitted model unless told otherwise (the rig's carbody shows about 15; three
#: leave a residual flexibility of ~1 dB at the carbody centre in 2-25 Hz)
DEFAULT_BENDING_MODES = 15

#: search bounds as factors of the nominal value (lower, upper)
BOUND_FACTORS = {
    "traction_rod_k_n_per_m": (0.05, 20.0), "primary_kz_n_per_m": (0.2, 5.0), "primary_cz_n_s_per_m": (0.05, 20.0),
    "primary_kx_n_per_m": (0.2, 5.0),
    "secondary_kz_n_per_m": (0.2, 5.0), "secondary_cz_n_s_per_m": (0.05, 20.0), "bending_1_hz": (0.7, 1.4),
    "bending_2_hz": (0.7, 1.4), "bending_1_damping": (0.05, 20.0), "bending_2_damping": (0.05, 20.0),
    "carbody_mass_kg": (0.5, 2.0), "bogie_mass_kg": (0.5, 2.0),
    "shaker_moving_mass_kg": (0.01, 50.0), "shaker_suspension_k_n_per_m": (0.005, 250.0),
    "rod_bush_hardening": (0.01, 50.0),
}


def expand(spec: str) -> tuple[str, ...]:
    """``"k_t,bending"`` -> the full names, in :data:`NAMES` order; ValueError names a bad item."""
    chosen = set()
    for item in (s.strip() for s in spec.split(",")):
        if not item:
            continue
        if item in ALL_NAMES:
            chosen.add(item)
        elif item in ALIASES:
            chosen.update(ALIASES[item])
        else:
            raise ValueError(f"unknown parameter {item!r} (known: {', '.join([*ALIASES, *ALL_NAMES])})")
    if not chosen:
        raise ValueError("no parameter named")
    return tuple(n for n in ALL_NAMES if n in chosen)


def nominal_values(options: ScaleModelOptions = ScaleModelOptions(), full: VehicleParameters = FULL_SCALE) -> dict:
    """The values of every name (and ``rod_attachment``) in the model built from ``options``, ``full``."""
    return dict(_nominal_values(options, full))


@lru_cache(maxsize=32)
def _nominal_values(options: ScaleModelOptions, full: VehicleParameters) -> dict:
    sm = ScaleModel(replace(options, traction_rod=True), full)
    p = sm.p
    return {
        "traction_rod_k_n_per_m": float(sm.k_t_n_per_m), "primary_kz_n_per_m": float(sm.primary_per_bogie_n_per_m),
        "primary_cz_n_s_per_m": 4 * p.c_zp, "primary_kx_n_per_m": 2 * p.k_xp,
        "secondary_kz_n_per_m": 2 * p.k_zs, "secondary_cz_n_s_per_m": 2 * p.c_zs,
        # from the parameter set: a model with fewer than two bending modes still has these values
        "bending_1_hz": float(p.f_bending_hz[0]), "bending_2_hz": float(p.f_bending_hz[1]),
        "bending_1_damping": float(p.xi_bending[0]), "bending_2_damping": float(p.xi_bending[1]),
        "carbody_mass_kg": p.m_c, "bogie_mass_kg": p.m_b,
        "rod_attachment": "above" if p.h_tb >= 0 else "below",
    }


def apply(values: dict, options: ScaleModelOptions = ScaleModelOptions(),
          full: VehicleParameters = FULL_SCALE) -> tuple[ScaleModelOptions, VehicleParameters]:
    """Options and full-scale parameters whose scale model has ``values`` (any subset of the names).

    Names not in ``values`` keep the values of ``options``/``full``; the primary stiffness is
    always carried over explicitly (``primary_source = "table_a1"`` with the equivalent ``k_zp``).
    """
    unknown = set(values) - set(NAMES) - {"rod_attachment"}
    if unknown:
        raise ValueError(f"unknown parameter {sorted(unknown)[0]!r}")
    merged = {**nominal_values(options, full), **values}
    if merged["rod_attachment"] not in ATTACHMENTS:
        raise ValueError(f"rod_attachment must be 'above' or 'below', not {merged['rod_attachment']!r}")
    for name in NAMES:
        if not float(merged[name]) > 0:
            raise ValueError(f"{name} = {merged[name]!r}: must be > 0")
    phi3 = options.length_scale**3
    mass_ratio_c = merged["carbody_mass_kg"] * phi3 / full.m_c
    mass_ratio_b = merged["bogie_mass_kg"] * phi3 / full.m_b
    f_bend = list(full.f_bending_hz)
    xi_bend = list(full.xi_bending)
    f_bend[0:2] = [merged["bending_1_hz"], merged["bending_2_hz"]]
    xi_bend[0:2] = [merged["bending_1_damping"], merged["bending_2_damping"]]
    new_full = replace(
        full,
        k_zp=merged["primary_kz_n_per_m"] * phi3 / 4, c_zp=merged["primary_cz_n_s_per_m"] * phi3 / 4,
        k_xp=merged["primary_kx_n_per_m"] * phi3 / 2,
        k_zs=merged["secondary_kz_n_per_m"] * phi3 / 2, c_zs=merged["secondary_cz_n_s_per_m"] * phi3 / 2,
        f_bending_hz=tuple(float(x) for x in f_bend), xi_bending=tuple(float(x) for x in xi_bend),
        m_c=full.m_c * mass_ratio_c, J_cy=full.J_cy * mass_ratio_c,
        m_b=full.m_b * mass_ratio_b, J_by=full.J_by * mass_ratio_b,
        h_tb=abs(full.h_tb) if merged["rod_attachment"] == "above" else -abs(full.h_tb),
    )
    new_options = replace(options, primary_source="table_a1", k_t_n_per_m=float(merged["traction_rod_k_n_per_m"]),
                          mode_damping=None)
    return new_options, new_full


class RigScaleModel(ScaleModel):
    """The scale model with each shaker's moving mass on the bogie's vertical DOF and its
    suspension as a spring from the bogie centre to the ground (0, 0: the plain model);
    ``rod_inputs``: two more force inputs, a unit force pair along each rod that shortens it
    (generalised force ``-a`` of the rod's link vector ``a``; columns 3, 4: front, rear);
    ``bush_stiffness_n_per_m``: (front, rear) linear springs added along the rods (the bush's
    linear part at the session's deflection, :mod:`analysis.identify.fit`)."""

    def __init__(self, options: ScaleModelOptions, full_scale: VehicleParameters,
                 shaker_moving_mass_kg: float = 0.0, shaker_suspension_k_n_per_m: float = 0.0,
                 rod_inputs: bool = False, bush_stiffness_n_per_m: tuple[float, float] = (0.0, 0.0)):
        self.shaker_moving_mass_kg = float(shaker_moving_mass_kg)
        self.shaker_suspension_k_n_per_m = float(shaker_suspension_k_n_per_m)
        self.rod_inputs = bool(rod_inputs and options.traction_rod)
        self.bush_stiffness_n_per_m = tuple(float(k) for k in bush_stiffness_n_per_m)
        super().__init__(options, full_scale)

    def _build(self, mb, modes) -> None:
        super()._build(mb, modes)
        if self.rod_inputs:
            for side, k_bush in zip(("f", "r"), self.bush_stiffness_n_per_m):
                rod = next(e for e in mb.elements if e.name == f"traction rod {side}")
                if k_bush:
                    mb.spring(f"rod bush {side}", dict(zip(mb.dofs, rod.a)), k_bush)
                mb.force(f"rod bush {side}", {dof: -float(v) for dof, v in zip(mb.dofs, rod.a) if v})

    def _add_shaker(self, mb, side: str, bogie_z: str) -> None:
        if self.shaker_moving_mass_kg:
            mb.mass(bogie_z, mb.masses[bogie_z] + self.shaker_moving_mass_kg)
        if self.shaker_suspension_k_n_per_m:
            mb.spring(f"shaker suspension {side}", {bogie_z: 1.0}, self.shaker_suspension_k_n_per_m)
        super()._add_shaker(mb, side, bogie_z)

    def describe(self) -> dict:
        out = super().describe()
        out["shaker_moving_mass_kg"] = self.shaker_moving_mass_kg
        out["shaker_suspension_k_n_per_m"] = self.shaker_suspension_k_n_per_m
        return out


def build(values: dict, traction_rod: bool, options: ScaleModelOptions = ScaleModelOptions(),
          full: VehicleParameters = FULL_SCALE, rod_inputs: bool = False,
          bush_stiffness_n_per_m: tuple[float, float] = (0.0, 0.0)) -> ScaleModel:
    """The scale model with ``values`` applied (vehicle names and, optionally, the shaker terms),
    with or without the traction rods; ``rod_inputs``: with the rods' force-pair inputs and the
    springs ``bush_stiffness_n_per_m`` along them (with the rods only; :class:`RigScaleModel`)."""
    vehicle = {k: v for k, v in values.items() if k not in SHAKER_NAMES and k not in ROD_NAMES}
    o, f = apply(vehicle, options, full)
    o = replace(o, traction_rod=traction_rod)
    shaker = {k: float(values.get(k, 0.0)) for k in SHAKER_NAMES}
    if not any(shaker.values()) and not (rod_inputs and traction_rod):
        return ScaleModel(o, f)
    return RigScaleModel(o, f, **shaker, rod_inputs=rod_inputs, bush_stiffness_n_per_m=bush_stiffness_n_per_m)
