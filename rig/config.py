"""Configuration: ``rig.toml`` + ``session.toml`` -> one validated, frozen :class:`Config`.

Every table of the TOML files maps onto a frozen dataclass below; keys state their
units. Validation is strict: an unknown key, a wrong type, a missing file, a TOML
syntax error or a value out of range raises :class:`ConfigError` with one line
naming the file, the key and the problem (the CLI turns it into exit status 2); reading a file
and a table is :mod:`rig.config_tables`.
The defaults ship inside the package (``rig/defaults/``), so ``rig run`` works from
any directory.
"""
from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from drivers import units
from drivers.interfaces import is_loopback, loopback_output
from drivers.registry import DEFAULT_BACKEND
from rig.config_tables import ConfigError, build_section, read_toml  # noqa: F401 - ConfigError, read_toml re-exported


@dataclass(frozen=True)
class RigSection:
    name: str = "scale model 1:24.5"
    backend: str = DEFAULT_BACKEND
    scale_factor: float = 24.5


@dataclass(frozen=True)
class ModelSection:
    """Scale-model options (see ``analysis.scale_model.ScaleModelOptions``)."""

    traction_rod: bool = True
    k_t_n_per_m: float | None = None
    n_bending_modes: int = 3
    third_mode_hz: float | None = None
    extra_mode_damping: float = 0.012
    suspension_damping: bool = True
    primary_source: str = "table2"


@dataclass(frozen=True)
class ShakerSection:
    force_constant_n_per_a: float = 13.0
    max_force_n: float = 200.0
    max_stroke_m: float = 0.005
    metres_per_volt: float = 0.0  # displacement-law calibration of the shaker's displacement loop (0 = none)


@dataclass(frozen=True)
class AmplifierSection:
    kind: str = "manual"
    gain_a_per_v: float = 0.1
    max_current_a: float = 15.0
    max_output_voltage_v: float = 20.0
    load_resistance_ohm: float = 0.5
    confirm_gain: bool = False


@dataclass(frozen=True)
class DaqSection:
    ao_range_v: float = 10.24
    ao_channels: tuple[str, ...] = ("shaker_front", "shaker_rear")
    ao_hardware_ids: tuple[int, ...] = (1, 2)


@dataclass(frozen=True)
class ChannelSection:
    name: str
    location: str
    unit: str  # one of drivers.units.UNITS; sensitivity_v_per_unit is volts per this unit
    sensitivity_v_per_unit: float = 1.0
    range_v: float = 10.24
    hardware_channel: int | str | None = None
    coupling: str = "DC"
    excitation: str = "none"
    serial_number: str = ""
    abort_peak_units: float | None = None
    abort_rms_units: float | None = None


@dataclass(frozen=True)
class SessionSection:
    name: str = "session"
    duration_s: float = 60.0
    sample_rate_hz: float = 2000.0
    block_size: int = 200
    seed: int = 1
    ramp_s: float = 2.0
    ramp_down_max_s: float = 0.5
    max_input_lag_s: float = 1.0  # real time: an input further behind the device aborts (docs/safety.md)


@dataclass(frozen=True)
class ExcitationSection:
    """``kind`` names the excitation (signals/excitations/registry.py); its own table
    ``[excitation.<kind>]`` is kept in ``Config.excitation_options`` and validated by the kind.
    ``speed_kmh`` and ``drive_law`` hold for every kind; the rest are the ``fra`` kind's keys."""

    kind: str = "fra"
    track_class: int = 6
    speed_kmh: float = 300.0
    fra_k: float = 0.25
    min_wavelength_m: float = 1.524
    max_wavelength_m: float = 304.8
    drive_law: str = "force"
    force_law: str = "base"  # force drive: "base" 2 k_pz z0 + 2 c_pz dz0/dt, or "spring" 2 k_pz z0
    highpass_hz: float = 0.0
    highpass_order: int = 4  # Butterworth order of the zero-phase high-pass's magnitude


from rig.control_config import ControlConfigError, ControllerSection, ControlSection  # noqa: E402


@dataclass(frozen=True)
class Config:
    """The complete resolved configuration of one session (SI units, frozen)."""

    rig: RigSection
    model: ModelSection
    shakers: ShakerSection
    amplifier: AmplifierSection
    daq: DaqSection
    channels: tuple[ChannelSection, ...]
    session: SessionSection
    excitation: ExcitationSection
    control: ControlSection = ControlSection()
    controller: ControllerSection = ControllerSection()
    backend_options: dict = field(default_factory=dict)
    excitation_options: dict = field(default_factory=dict)  # {kind: its [excitation.<kind>] table}
    rig_file: str = ""
    session_file: str = ""

    @property
    def response_channels(self) -> tuple[ChannelSection, ...]:
        return tuple(c for c in self.channels if not is_loopback(c.location))

    @property
    def loopback_channels(self) -> tuple[ChannelSection, ...]:
        return tuple(c for c in self.channels if is_loopback(c.location))

    @property
    def n_samples(self) -> int:
        return int(round(self.session.duration_s * self.session.sample_rate_hz))

    def replace(self, **sections) -> "Config":
        return dataclasses.replace(self, **sections)


RIG_TABLES = {"rig": RigSection, "model": ModelSection, "shakers": ShakerSection,
              "amplifier": AmplifierSection, "daq": DaqSection, "control": ControlSection}
SESSION_TABLES = {"session": SessionSection, "excitation": ExcitationSection, "controller": ControllerSection}


def default_path(name: str) -> Path:
    """Path of a config shipped in the package (``rig/defaults/NAME``)."""
    return Path(str(resources.files("rig") / "defaults" / name))


def _positive(file: str, where: str, key: str, value: float) -> None:
    if not value > 0:
        raise ConfigError(f"{file}: [{where}] {key} = {value!r}: must be > 0")


def _validate(cfg: Config) -> None:
    from rig.config_limits import check_config  # finite, positive, within a physical range

    bad = check_config(cfg)
    if bad is not None:
        raise ConfigError(f"{bad[0]}: {bad[1]}")
    rf, sf = cfg.rig_file, cfg.session_file
    s, e = cfg.session, cfg.excitation
    for key in ("duration_s", "sample_rate_hz"):
        _positive(sf, "session", key, getattr(s, key))
    if s.block_size < 1:
        raise ConfigError(f"{sf}: [session] block_size = {s.block_size}: must be >= 1")
    if s.ramp_s < 0:
        raise ConfigError(f"{sf}: [session] ramp_s = {s.ramp_s}: must be >= 0")
    if 2 * s.ramp_s > s.duration_s:
        raise ConfigError(f"{sf}: [session] duration_s = {s.duration_s:g}: must be >= 2 x ramp_s = {2 * s.ramp_s:g} s "
                          f"(the fade-in and fade-out)")
    if s.ramp_down_max_s <= 0:
        raise ConfigError(f"{sf}: [session] ramp_down_max_s = {s.ramp_down_max_s}: must be > 0")
    if s.seed < 0:
        raise ConfigError(f"{sf}: [session] seed = {s.seed}: must be >= 0")
    from signals.excitations.registry import KINDS

    if e.kind not in KINDS:
        raise ConfigError(f"{sf}: [excitation] kind = {e.kind!r}: unknown (known: {', '.join(KINDS)})")
    for name in cfg.excitation_options:
        if name not in KINDS:
            raise ConfigError(f"{sf}: unknown table [excitation.{name}] (known: {', '.join(KINDS)})")
    if e.track_class not in range(1, 7):
        raise ConfigError(f"{sf}: [excitation] track_class = {e.track_class}: FRA classes are 1 to 6")
    _positive(sf, "excitation", "speed_kmh", e.speed_kmh)
    _positive(sf, "excitation", "fra_k", e.fra_k)
    if not 0 < e.min_wavelength_m < e.max_wavelength_m:
        raise ConfigError(f"{sf}: [excitation] min_wavelength_m/max_wavelength_m: need 0 < min < max")
    if e.drive_law not in ("force", "displacement"):
        raise ConfigError(f"{sf}: [excitation] drive_law = {e.drive_law!r}: must be 'force' or 'displacement'")
    if e.force_law not in ("base", "spring"):
        raise ConfigError(f"{sf}: [excitation] force_law = {e.force_law!r}: must be 'base' or 'spring'")
    if e.highpass_hz < 0:
        raise ConfigError(f"{sf}: [excitation] highpass_hz = {e.highpass_hz}: must be >= 0 (0 = off)")
    if e.highpass_order < 1:
        raise ConfigError(f"{sf}: [excitation] highpass_order = {e.highpass_order}: must be >= 1")
    if e.drive_law == "displacement" and not cfg.shakers.metres_per_volt > 0:
        raise ConfigError(f"{rf}: [shakers] metres_per_volt = {cfg.shakers.metres_per_volt}: drive_law 'displacement' needs a calibration > 0")
    _positive(rf, "rig", "scale_factor", cfg.rig.scale_factor)
    _positive(rf, "shakers", "force_constant_n_per_a", cfg.shakers.force_constant_n_per_a)
    _positive(rf, "amplifier", "gain_a_per_v", cfg.amplifier.gain_a_per_v)
    if cfg.model.primary_source not in ("table2", "table_a1"):
        raise ConfigError(f"{rf}: [model] primary_source = {cfg.model.primary_source!r}: must be 'table2' or 'table_a1'")
    if len(cfg.daq.ao_channels) != 2 or len(cfg.daq.ao_hardware_ids) != 2:
        raise ConfigError(f"{rf}: [daq] ao_channels / ao_hardware_ids: the rig has exactly two shakers")
    names = [c.name for c in cfg.channels]
    if not names:
        raise ConfigError(f"{rf}: [[channels]] at least one input channel is required")
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ConfigError(f"{rf}: [[channels]] duplicate channel name {sorted(dup)[0]!r}")
    for i, c in enumerate(cfg.channels):
        where = f"channels[{i}] ({c.name})"
        _positive(rf, where, "sensitivity_v_per_unit", c.sensitivity_v_per_unit)
        try:
            units.lookup(c.unit)
        except units.UnknownUnitError as exc:
            raise ConfigError(f"{rf}: [{where}] unit = {c.unit!r}: {exc}") from None
        _positive(rf, where, "range_v", c.range_v)
        if is_loopback(c.location) and loopback_output(c.location) not in cfg.daq.ao_channels:
            raise ConfigError(f"{rf}: [{where}] location = {c.location!r}: no such output in [daq] ao_channels")
    loops = {c.location for c in cfg.loopback_channels}
    if len(loops) != len(cfg.loopback_channels):
        raise ConfigError(f"{rf}: [[channels]] two channels record the same loopback")
    from rig.control_config import validate as validate_control

    try:
        validate_control(cfg)
    except ControlConfigError as exc:
        raise ConfigError(str(exc)) from None


_KEY_ERROR = re.compile(r"^(?P<file>.*?): \[(?P<table>[^\]]+)\] (?P<key>\w+) = (?P<value>.*?): (?P<reason>.*)$", re.S)


def name_override(message: str, flags: dict[str, str], overrides: dict) -> str:
    """An error about a key the command line set, told in the command line's words:
    ``--speed-kmh -5: must be > 0 (it sets [excitation] speed_kmh of session.toml)`` rather
    than a line about a file the user never touched. ``flags``: {"table.key": "--flag"}."""
    m = _KEY_ERROR.match(message)
    if not m:
        return message
    key = f"{m['table']}.{m['key']}"
    if key not in flags or key not in overrides:
        return message
    return (f"{flags[key]} {overrides[key]:g}: {m['reason']} (it sets [{m['table']}] {m['key']} of "
            f"{Path(m['file']).name})" if isinstance(overrides[key], (int, float)) else
            f"{flags[key]} {overrides[key]}: {m['reason']} (it sets [{m['table']}] {m['key']} of {Path(m['file']).name})")


def load_config(rig_path: str | Path | None = None, session_path: str | Path | None = None,
                overrides: dict | None = None, cli_flags: dict[str, str] | None = None) -> Config:
    """Load, merge and validate the two files; ``overrides``: {"section.key": value};
    ``cli_flags``: {"section.key": "--flag"} for the overrides that came from the command
    line, so that an error about one names the flag (:func:`name_override`)."""
    try:
        return _load_config(rig_path, session_path, overrides)
    except ConfigError as exc:
        if not cli_flags:
            raise
        raise ConfigError(name_override(str(exc), cli_flags, overrides or {})) from None


def _load_config(rig_path, session_path, overrides) -> Config:
    session_path = Path(session_path) if session_path else default_path("session.toml")
    session_data = read_toml(session_path)
    if not rig_path:  # a controlled session may name its rig ([controller] rig_file)
        from rig.control_config import session_rig_file

        rig_path = session_rig_file(session_data, session_path)
    rig_path = Path(rig_path) if rig_path else default_path("sim-rig.toml")
    rig_data = read_toml(rig_path)
    rf, sf = str(rig_path), str(session_path)
    for key, value in (overrides or {}).items():
        table, *inner, name = key.split(".")  # "excitation.random.rms_m": a kind's table
        target = (session_data if table in SESSION_TABLES else rig_data).setdefault(table, {})
        for part in inner:
            target = target.setdefault(part, {})
        target[name] = value
    allowed_rig = set(RIG_TABLES) | {"channels", "backend"}
    for key in rig_data:
        if key not in allowed_rig:
            raise ConfigError(f"{rf}: unknown table [{key}] (known: {', '.join(sorted(allowed_rig))})")
    for key in session_data:
        if key not in SESSION_TABLES:
            raise ConfigError(f"{sf}: unknown table [{key}] (known: {', '.join(SESSION_TABLES)})")
    excitation_options = {}
    if isinstance(session_data.get("excitation"), dict):
        exc = session_data["excitation"]
        excitation_options = {k: exc.pop(k) for k in [k for k, v in exc.items() if isinstance(v, dict)]}
    sections = {name: build_section(cls, rig_data.get(name, {}), rf, name) for name, cls in RIG_TABLES.items()}
    sections.update({name: build_section(cls, session_data.get(name, {}), sf, name)
                     for name, cls in SESSION_TABLES.items()})
    raw_channels = rig_data.get("channels", [])
    if not isinstance(raw_channels, list):
        raise ConfigError(f"{rf}: channels must be an array of tables ([[channels]])")
    channels = tuple(build_section(ChannelSection, c, rf, f"channels[{i}]") for i, c in enumerate(raw_channels))
    backend_options = rig_data.get("backend", {})
    if not isinstance(backend_options, dict):
        raise ConfigError(f"{rf}: [backend] must be a table")
    cfg = Config(channels=channels, backend_options=backend_options, excitation_options=excitation_options,
                 rig_file=rf, session_file=sf, **sections)
    _validate(cfg)
    return cfg


def to_toml(cfg: Config) -> str:
    """The complete resolved configuration as TOML text (stored in every session file)."""
    lines: list[str] = [f"# resolved from {cfg.rig_file} and {cfg.session_file}"]

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + "}"
        raise TypeError(type(v))

    def table(header: str, obj: Any) -> None:
        lines.append(f"\n{header}")
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if v is not None:
                lines.append(f"{f.name} = {value(v)}")

    for name in (*RIG_TABLES, *SESSION_TABLES):
        table(f"[{name}]", getattr(cfg, name))
    for c in cfg.channels:
        table("[[channels]]", c)
    for name, opts in cfg.excitation_options.items():
        lines.append(f"\n[excitation.{name}]")
        lines.extend(f"{k} = {value(v)}" for k, v in opts.items())
    for name, opts in cfg.backend_options.items():
        if isinstance(opts, dict):
            lines.append(f"\n[backend.{name}]")
            lines.extend(f"{k} = {value(v)}" for k, v in opts.items())
    return "\n".join(lines) + "\n"
