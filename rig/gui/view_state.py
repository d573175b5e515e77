"""What the live-view panels show, computed from the blocks of a session (no Qt).

:class:`SessionMeta` describes a session: channels, limits, the scale model and the
excitation spec, built from a prepared session (``rig run --gui``) or from a session file's
attributes (``rig view``). :class:`ViewState` is fed ``(start, volts)`` blocks as read from
the live bus or the file and keeps: the trace window, the running Welch spectra of every
channel (ramps excluded: only samples in ``[ramp, n_planned - ramp)`` enter the averages),
the over-range flags (latched, :func:`rig.safety.check_block` rules), the drive level of
the last second against its limits, the number of samples seen and of display frames
lost (gaps in the block sequence). The predicted PSD of each response channel comes from
:meth:`analysis.scale_model.ScaleModel.psd_nominal` (the excitation spec's target z0 PSD
and bogie delay) or from the running measured drive CSD (``psd_from_forces``), as
``rig analyze`` does.
"""
from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass, field, fields

import numpy as np

from analysis.scale_model import ScaleModel, ScaleModelOptions
from analysis.spectra import bogie_base_anti_peaks_hz
from drivers.interfaces import is_loopback, loopback_output
from rig.gui.live_spectra import LiveSpectraOptions, RunningWelch, TraceBuffer
from rig.safety import ChannelLimit, check_block
from signals.drive import ExcitationSpec

PREDICTIONS = ("nominal", "measured drive")
LEVEL_WINDOW_S = 1.0


@dataclass(frozen=True)
class DriveLimits:
    """Limits the drive is shown against: D/A range (V), amplifier current (A), shaker force (N)."""

    ao_range_v: float
    gain_a_per_v: float
    max_current_a: float
    force_constant_n_per_a: float
    max_force_n: float

    def utilisation(self, peak_v: float) -> tuple[float, str]:
        """Largest fraction of a limit reached by a drive peak of ``peak_v`` volts, and its name."""
        ratios = {"D/A range": peak_v / self.ao_range_v,
                  "current": peak_v * self.gain_a_per_v / self.max_current_a,
                  "force": peak_v * self.gain_a_per_v * self.force_constant_n_per_a / self.max_force_n}
        name = max(ratios, key=ratios.get)
        return float(ratios[name]), name


@dataclass
class SessionMeta:
    """Channels (``/ai`` order), limits, model and excitation of one session."""

    names: list[str]
    units: list[str]
    sensitivity: np.ndarray
    locations: list[str]
    limits: list[ChannelLimit]
    ao_names: list[str]
    fs_hz: float
    n_planned: int
    ramp_samples: int
    drive: DriveLimits
    newton_per_volt: float
    model: ScaleModel | None
    spec: ExcitationSpec | None
    title: str = ""
    force_csd: object = None  # callable f (n_f,) -> predicted (n_f, 2, 2) input-force CSD, N^2/Hz; or None
    excitation_delay_s: float | None = None
    extras: dict = field(default_factory=dict)

    @property
    def response(self) -> list[int]:
        return [i for i, loc in enumerate(self.locations) if not is_loopback(loc)]

    @property
    def drives(self) -> list[int]:
        """Loopback channels in ``/ao`` order (front, rear)."""
        found = {}
        for i, loc in enumerate(self.locations):
            if loopback_output(loc) in self.ao_names:
                found[self.ao_names.index(loopback_output(loc))] = i
        return [found[k] for k in sorted(found)]

    @property
    def delay_s(self) -> float | None:
        return self.spec.delay_s if self.spec is not None else self.excitation_delay_s

    @classmethod
    def from_prepared(cls, prepared) -> "SessionMeta":
        from rig.setup import channel_limits

        cfg = prepared.cfg
        source = prepared.excitation  # a DriveSource, or a controller's drive source
        spec = getattr(source, "spec", None)
        kind = getattr(source, "excitation", None)
        title = f"{cfg.session.name} — {kind.label() if kind is not None else 'controlled drive'}, {cfg.rig.backend}"
        from drivers import units  # the view shows SI, like every reader of a session file

        return cls(names=[c.name for c in cfg.channels], units=[units.si_unit(c.unit) for c in cfg.channels],
                   sensitivity=np.array([units.si_sensitivity(c.sensitivity_v_per_unit, c.unit) for c in cfg.channels]),
                   locations=[c.location for c in cfg.channels], limits=channel_limits(cfg),
                   ao_names=list(cfg.daq.ao_channels), fs_hz=cfg.session.sample_rate_hz, n_planned=cfg.n_samples,
                   ramp_samples=int(round(cfg.session.ramp_s * cfg.session.sample_rate_hz)),
                   drive=DriveLimits(cfg.daq.ao_range_v, cfg.amplifier.gain_a_per_v, cfg.amplifier.max_current_a,
                                     cfg.shakers.force_constant_n_per_a, cfg.shakers.max_force_n),
                   newton_per_volt=float(prepared.attrs["newton_per_volt"]),  # the file's: one calibration
                   model=prepared.model, spec=spec, title=title,
                   force_csd=getattr(source, "predicted_force_csd", None),
                   excitation_delay_s=_delay_of(kind) if kind is not None else None)

    @classmethod
    def from_file(cls, sf) -> "SessionMeta":
        """From an opened :class:`rig.session_file.SessionFile`; missing records degrade
        gracefully (no prediction without ``model_json`` / ``excitation_json``)."""
        from rig.session_file import SessionFileError, attr_text as _text

        attrs = sf.attrs
        try:
            cfg = tomllib.loads(_text(attrs["config_toml"]))
        except tomllib.TOMLDecodeError as exc:
            raise SessionFileError(f"{sf.path}: attribute 'config_toml' is not valid TOML ({exc})") from None
        chans = {c.get("name"): c for c in cfg.get("channels", [])}
        fs = sf.sample_rate_hz
        ai = sf.h5["ai"]
        range_v = (np.asarray(ai.attrs["range_v"], dtype=float) if "range_v" in ai.attrs
                   else np.array([float(chans.get(n, {}).get("range_v", np.inf)) for n in sf.names]))
        from drivers import units

        def si(value, unit):  # an abort limit in the channel's unit -> SI, like sf.sensitivity
            return None if value is None else float(value) * units.lookup(unit).to_si

        file_units = sf.file_units or sf.units
        limits = [ChannelLimit(n, float(s), float(r), si(chans.get(n, {}).get("abort_peak_units"), fu),
                               si(chans.get(n, {}).get("abort_rms_units"), fu), u)
                  for n, s, r, u, fu in zip(sf.names, sf.sensitivity, range_v, sf.units, file_units)]
        daq, amp, shk = cfg.get("daq", {}), cfg.get("amplifier", {}), cfg.get("shakers", {})
        drive = DriveLimits(float(daq.get("ao_range_v", 10.24)), float(amp.get("gain_a_per_v", 1.0)),
                            float(amp.get("max_current_a", np.inf)), float(shk.get("force_constant_n_per_a", 1.0)),
                            float(shk.get("max_force_n", np.inf)))
        model = spec = None
        described = sf.json_attr("model_json", None)
        if described:
            try:
                model = ScaleModel(ScaleModelOptions(**described.get("options", {})))
            except (TypeError, ValueError):
                model = None
        exc = sf.json_attr("excitation_json", None)
        force_csd, exc_delay, label = None, None, ""
        if exc and exc.get("kind", "fra") == "fra":
            known = {f.name for f in fields(ExcitationSpec)}
            try:
                spec = ExcitationSpec(**{k: v for k, v in exc.items() if k in known})
                label = f"FRA class {spec.track_class}, {spec.speed_kmh:g} km/h full scale, seed {spec.seed}"
            except (TypeError, ValueError):
                spec = None
            unusable = _unphysical_delay(spec) if spec is not None else None
            if unusable:  # e.g. speed_kmh = -300: no prediction, no anti-peaks (their list never ended)
                spec, label = None, f"excitation record not used: {unusable}"
        elif exc:
            source = _source_from_record(exc)
            if source is not None:
                force_csd, exc_delay, label = (source.predicted_force_csd, _delay_of(source.excitation),
                                               source.excitation.label())
                unusable = _unphysical_delay(source.excitation)
                if unusable:
                    force_csd, exc_delay, label = None, None, f"excitation record not used: {unusable}"
            label = label or str(exc.get("kind"))
        ao_names = [_text(x) for x in sf.h5["ao"].attrs.get("names", [])]
        session = cfg.get("session", {})
        n_planned = int(attrs.get("n_samples_planned", round(float(session.get("duration_s", 0)) * fs)))
        title = (f"{sf.path.name}: {_text(attrs.get('session_name', ''))} — {label or 'no excitation record'}, "
                 f"{_text(attrs['backend'])}")
        return cls(names=list(sf.names), units=list(sf.units), sensitivity=np.asarray(sf.sensitivity, float),
                   locations=list(sf.locations), limits=limits, ao_names=ao_names, fs_hz=fs, n_planned=n_planned,
                   ramp_samples=int(round(float(session.get("ramp_s", 0.0)) * fs)), drive=drive,
                   newton_per_volt=_file_newton_per_volt(attrs, exc, drive),
                   model=model, spec=spec, title=title, force_csd=force_csd, excitation_delay_s=exc_delay)


def _file_newton_per_volt(attrs, exc: dict | None, drive: DriveLimits) -> float:
    """``newton_per_volt`` of a file; older files without it: the recorded calibration, else the
    shaker's gain x force constant (``signals.calibration``)."""
    from signals.calibration import DriveCalibration

    if "newton_per_volt" in attrs:
        return float(attrs["newton_per_volt"])
    if exc and isinstance(exc.get("calibration"), dict):
        try:
            return DriveCalibration.from_dict(exc["calibration"]).newton_per_volt
        except (TypeError, ValueError):
            pass
    return DriveCalibration(amplifier_gain_a_per_v=drive.gain_a_per_v,
                            force_constant_n_per_a=drive.force_constant_n_per_a).shaker_newton_per_volt


def _delay_of(excitation) -> float | None:
    """The rear-input delay of a kind that has one (fra, track_file), else None."""
    spec = getattr(excitation, "spec", None)
    return spec.delay_s if spec is not None else getattr(excitation, "delay_s", None)


def _unphysical_delay(excitation) -> str | None:
    """Why the rear-input delay of an excitation (an ExcitationSpec, or a kind with ``delay_s``)
    read from a file is unusable, or None: it must lie in the range a session file may record
    for ``bogie_delay_s`` (:data:`rig.session_checks.ROOT_RANGES`). A kind without a delay: None."""
    from rig.session_checks import ROOT_RANGES

    lo, hi = ROOT_RANGES["bogie_delay_s"][:2]
    speed = getattr(excitation, "speed_kmh", None)
    at = f"speed_kmh = {speed:g}" if isinstance(speed, (int, float)) else "the recorded speed"
    try:
        delay_s = _delay_of(excitation)
        if delay_s is None:
            return None
        delay_s = float(delay_s)
    except (ArithmeticError, TypeError, ValueError):
        return f"{at} gives no bogie delay"
    if not lo <= delay_s <= hi:  # NaN fails too
        return f"{at} gives a bogie delay of {delay_s:g} s (not in [{lo:g}, {hi:g}] s)"
    return None


def _source_from_record(exc: dict):
    """The drive source of an ``excitation_json`` record (kind + calibration), or None when
    it cannot be rebuilt (e.g. the replayed file is gone)."""
    from signals.calibration import DriveCalibration
    from signals.drive_source import DriveSource
    from signals.excitations.registry import from_description

    try:
        return DriveSource(from_description(exc), DriveCalibration.from_dict(exc.get("calibration", {})),
                           float(exc.get("ramp_s", 0.0)))
    except (KeyError, TypeError, ValueError, OSError):
        return None


def _json_default(o):
    return o.tolist() if isinstance(o, np.ndarray) else str(o)


class ViewState:
    """Accumulates what the panels show; ``feed(start, volts)`` with volts (n, n_ai) as read."""

    def __init__(self, meta: SessionMeta, options: LiveSpectraOptions = LiveSpectraOptions(),
                 trace_window_s: float = 10.0):
        self.meta = meta
        n = len(meta.names)
        self.welch = RunningWelch(n, meta.fs_hz, options)
        self.traces = TraceBuffer(n, meta.fs_hz, trace_window_s)
        self.levels = TraceBuffer(n, meta.fs_hz, LEVEL_WINDOW_S)
        self.samples_seen = 0  # highest sample index + 1 received
        self.samples_received = 0
        self.gaps = 0  # display frames lost (discontinuities in the received blocks)
        self.over_range: dict[str, float] = {}  # channel -> time (s) first flagged
        self._next: int | None = None
        self._pred_cache: dict = {}

    @property
    def options(self) -> LiveSpectraOptions:
        return self.welch.options

    def set_options(self, options: LiveSpectraOptions) -> None:
        self.welch.set_options(options)
        self._pred_cache.clear()

    def reset_averages(self) -> None:
        self.welch.reset()

    def feed(self, start: int, volts: np.ndarray) -> None:
        volts = np.asarray(volts, dtype=float)
        n = len(volts)
        if n == 0:
            return
        if self._next is not None and start != self._next:
            self.gaps += 1
        self._next = start + n
        self.samples_seen = max(self.samples_seen, start + n)
        self.samples_received += n
        for kind, detail in check_block(self.meta.limits, volts):
            if kind == "over-range":
                name = detail.split(":", 1)[0]
                self.over_range.setdefault(name, start / self.meta.fs_hz)
        eng = volts / self.meta.sensitivity
        self.traces.feed(start, eng)
        self.levels.feed(start, volts)
        lo = self.meta.ramp_samples
        hi = self.meta.n_planned - self.meta.ramp_samples if self.meta.n_planned > 2 * lo else self.meta.n_planned
        a, b = max(start, lo), min(start + n, hi)
        if b > a:
            self.welch.feed(a, eng[a - start:b - start])

    # -- panel data ------------------------------------------------------------------------
    def psd(self) -> tuple[np.ndarray, np.ndarray]:
        """Frequencies (n_f,) Hz and running PSD (n_f, n_ch) in engineering units^2/Hz."""
        return self.welch.frequency_hz, self.welch.psd()

    def coherence(self) -> np.ndarray | None:
        """Coherence of every channel with the front drive loopback (n_f, n_ch), or None."""
        drives = self.meta.drives
        if not drives or self.welch.n_averages == 0:
            return None
        return self.welch.coherence(drives[0])

    def predicted(self, kind: str = "nominal") -> dict[str, np.ndarray]:
        """Predicted PSD per response channel name, on ``welch.frequency_hz``: ``kind``
        "nominal" (target excitation) or "measured drive" (running loopback CSD)."""
        meta, f = self.meta, self.welch.frequency_hz
        if meta.model is None:
            return {}
        resp = [i for i in meta.response if meta.locations[i] in meta.model.outputs]
        if not resp:
            return {}
        locs = [meta.locations[i] for i in resp]
        if kind == "nominal":
            if meta.spec is None and meta.force_csd is None:
                return {}
            key = ("nominal", f.size)
            if key not in self._pred_cache and meta.spec is None:
                pos = f > 0
                pred = np.zeros((f.size, len(locs)))
                pred[pos] = meta.model.psd_from_forces(f[pos], meta.force_csd(f[pos]), locs)
                self._pred_cache[key] = pred
            if key not in self._pred_cache:
                fz = np.where(f > 0, f, np.nan)
                z0 = np.nan_to_num(meta.spec.z0_psd_model(np.nan_to_num(fz, nan=1.0)))
                z0[f <= 0] = 0.0
                law = meta.spec.force_law if meta.spec.uses_rate else "spring"  # files before the base law: spring
                self._pred_cache[key] = meta.model.psd_nominal(f, z0, meta.spec.delay_s, locs, force_law=law)
            pred = self._pred_cache[key]
        elif kind == "measured drive":
            drives = meta.drives
            if len(drives) != 2 or self.welch.n_averages == 0:
                return {}
            S = self.welch.csd_of(drives) * meta.newton_per_volt**2  # drive volts -> shaker force
            pred = meta.model.psd_from_forces(f, S, locs)
        else:
            raise ValueError(f"prediction must be one of {PREDICTIONS}")
        return {meta.names[i]: pred[:, k] for k, i in enumerate(resp)}

    def anti_peaks_hz(self, f_max_hz: float) -> list[float]:
        return bogie_base_anti_peaks_hz(self.meta.delay_s, f_max_hz) if self.meta.delay_s else []

    def drive_levels(self) -> list[tuple[str, float, str]]:
        """Per channel: (name, fraction of its limit reached over the last second, which limit).

        Drives: the largest of D/A range, amplifier current and shaker force; responses:
        the peak against the abort limit (or the converter range if no abort limit)."""
        _, volts = self.levels.view()
        if volts.size == 0:
            return []
        peak = np.abs(volts).max(axis=0)
        out = []
        for i in self.meta.drives:
            ratio, which = self.meta.drive.utilisation(float(peak[i]))
            out.append((self.meta.names[i], ratio, which))
        for i in self.meta.response:
            lim = self.meta.limits[i]
            if lim.peak_units:
                out.append((lim.name, float(peak[i] / lim.sensitivity_v_per_unit / lim.peak_units), "abort"))
            else:
                out.append((lim.name, float(peak[i] / lim.range_v), "range"))
        return out

    def snapshot(self) -> dict:
        """JSON-able summary (for checks): averages, samples, gaps, flags."""
        return json.loads(json.dumps({"n_averages": self.welch.n_averages, "averaging": self.options.averaging,
                                      "samples_seen": self.samples_seen, "gaps": self.gaps,
                                      "over_range": self.over_range}, default=_json_default))
