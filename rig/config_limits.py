"""Physical ranges of every safety-relevant number of the configuration.

A value can switch safety off without being "wrong" for Python: ``abort_peak_units = nan``
never compares greater, ``load_resistance_ohm = -1`` makes the output-voltage check pass,
``ramp_down_max_s = 1000`` makes Ctrl-C take 17 minutes to reach zero drive. Every number
below must be finite and within its range; the message names the file, the key and the range.

:func:`check_tree` guards the parsed TOML itself: nesting deeper than :data:`MAX_DEPTH` and
integers outside TOML's 64-bit range are refused before any other code walks or prints them
(a 5,000-digit integer cannot even be formatted by Python).
"""
from __future__ import annotations

import math

MAX_DEPTH = 32
INT64 = (-2**63, 2**63 - 1)
MAX_BLOCK_SAMPLES = 2**20
MAX_BLOCK_S = 1.0

# (table, key): (low, high, low_inclusive, unit); None values (optional keys) are not checked.
RANGES = {
    ("rig", "scale_factor"): (1.0, 1000.0, True, ""),
    ("model", "k_t_n_per_m"): (0.0, 1e9, False, "N/m"),
    ("model", "third_mode_hz"): (0.0, 1e4, False, "Hz"),
    ("model", "extra_mode_damping"): (0.0, 1.0, True, ""),
    ("model", "n_bending_modes"): (0, 50, True, ""),
    ("shakers", "force_constant_n_per_a"): (0.0, 1e3, False, "N/A"),
    ("shakers", "max_force_n"): (0.0, 1e4, False, "N"),
    ("shakers", "max_stroke_m"): (0.0, 0.5, False, "m"),
    ("shakers", "metres_per_volt"): (0.0, 1.0, True, "m/V"),
    ("amplifier", "gain_a_per_v"): (0.0, 100.0, False, "A/V"),
    ("amplifier", "max_current_a"): (0.0, 1e3, False, "A"),
    ("amplifier", "max_output_voltage_v"): (0.0, 1e3, False, "V"),
    ("amplifier", "load_resistance_ohm"): (0.0, 1e4, False, "ohm"),
    ("daq", "ao_range_v"): (0.0, 20.0, False, "V"),
    ("session", "duration_s"): (0.0, 48 * 3600.0, False, "s"),
    ("session", "sample_rate_hz"): (100.0, 200_000.0, True, "Hz"),
    ("session", "ramp_s"): (0.0, 60.0, True, "s"),
    ("session", "ramp_down_max_s"): (0.0, 5.0, False, "s"),
    ("session", "max_input_lag_s"): (0.0, 10.0, False, "s"),
    ("session", "seed"): (0, INT64[1], True, ""),
    ("excitation", "speed_kmh"): (0.0, 1000.0, False, "km/h"),
    ("excitation", "fra_k"): (0.0, 10.0, False, ""),
    ("excitation", "min_wavelength_m"): (0.01, 1e4, True, "m"),
    ("excitation", "max_wavelength_m"): (0.01, 1e4, True, "m"),
    ("excitation", "highpass_order"): (1, 16, True, ""),
}
CHANNEL_RANGES = {
    "sensitivity_v_per_unit": (0.0, 1e4, False, "V/unit"),
    "range_v": (0.0, 20.0, False, "V"),
    "abort_peak_units": (0.0, 1e9, False, "units"),
    "abort_rms_units": (0.0, 1e9, False, "units"),
}

# Backend options are declared by each backend (``OPTION_RANGES`` in its module, read through
# drivers.registry.option_ranges); a range of two integers asks for an integer.


class LimitError(ValueError):
    """One line naming the key and its valid range (the caller adds the file)."""


def fmt(value) -> str:
    """``repr`` that never fails (Python refuses to format integers over 4,300 digits)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**30:
        return f"an integer of about {value.bit_length() * 0.30103:.0f} digits"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _interval(low, high, low_inclusive, unit) -> str:
    u = f" {unit}" if unit else ""
    return f"{'[' if low_inclusive else '('}{low:g}, {high:g}]{u}"


def check_value(where: str, key: str, value, low, high, low_inclusive=True, unit="") -> None:
    """Raise :class:`LimitError` unless ``value`` is a finite number in the range (None passes)."""
    if value is None:
        return
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value >= low if low_inclusive else value > low) and value <= high
    if not ok:
        raise LimitError(f"[{where}] {key} = {fmt(value)}: must be a finite number in "
                         f"{_interval(low, high, low_inclusive, unit)}")


def check_tree(data, path: str = "") -> None:
    """Refuse nesting deeper than :data:`MAX_DEPTH` and integers outside 64 bits (iterative walk)."""
    stack = [(data, path, 0)]
    while stack:
        node, where, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise LimitError(f"{where or 'top level'}: nested more than {MAX_DEPTH} levels deep")
        if isinstance(node, dict):
            stack.extend((v, f"{where}.{k}" if where else str(k), depth + 1) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, f"{where}[{i}]", depth + 1) for i, v in enumerate(node))
        elif isinstance(node, int) and not isinstance(node, bool) and not INT64[0] <= node <= INT64[1]:
            raise LimitError(f"{where}: {fmt(node)} is outside the 64-bit integer range of TOML")


def check_config(cfg) -> tuple[str, str] | None:
    """The first out-of-range number of a :class:`rig.config.Config` as ``(file, message)``, or None."""
    rig_tables = {"rig", "model", "shakers", "amplifier", "daq"}
    for (table, key), spec in RANGES.items():
        file = cfg.rig_file if table in rig_tables else cfg.session_file
        try:
            check_value(table, key, getattr(getattr(cfg, table), key), *spec)
        except LimitError as exc:
            return file, str(exc)
    for i, ch in enumerate(cfg.channels):
        for key, spec in CHANNEL_RANGES.items():
            try:
                check_value(f"channels[{i}] ({ch.name})", key, getattr(ch, key), *spec)
            except LimitError as exc:
                return cfg.rig_file, str(exc)
    from drivers.registry import BACKENDS, option_ranges

    for backend, options in cfg.backend_options.items():
        if backend not in BACKENDS or not isinstance(options, dict):
            continue  # an unknown backend table is reported by the backend's own checks
        for key, spec in option_ranges(backend).items():
            value = options.get(key)
            try:
                integer = isinstance(spec[0], int) and isinstance(spec[1], int)
                if integer and value is not None and (isinstance(value, bool) or not isinstance(value, int)):
                    raise LimitError(f"[backend.{backend}] {key} = {fmt(value)}: must be an integer in "
                                     f"{_interval(*spec)}")
                check_value(f"backend.{backend}", key, value, *spec)
            except LimitError as exc:
                return cfg.rig_file, str(exc)
    s = cfg.session
    max_block = int(min(MAX_BLOCK_SAMPLES, MAX_BLOCK_S * s.sample_rate_hz))
    try:
        check_value("session", "block_size", s.block_size, 1, max_block, True,
                    f"samples (at most {MAX_BLOCK_S:g} s of samples and 2^20)")
        check_value("excitation", "highpass_hz", cfg.excitation.highpass_hz, 0.0, s.sample_rate_hz / 4, True,
                    "Hz (0 = off; at most a quarter of sample_rate_hz)")
    except LimitError as exc:
        return cfg.session_file, str(exc)
    return None
