"""``create(spec)`` for NI-DAQmx hardware (registry name ``"nidaqmx"``).

Options (``[backend.nidaqmx]``): ``device`` ("Dev1"), ``ai_buffer_s`` (2), ``ao_buffer_s`` (1),
``prefill_blocks`` (2), ``write_timeout_s`` (10), ``enable_line`` (a digital output line such
as "Dev1/port0/line0" driving the amplifier-enable relay; none by default), ``watchdog_s``
(0 = off: the device's watchdog timer sets the outputs to 0 V and the enable line low when
no block was written for this long, see :mod:`drivers.ni.watchdog`), ``amplifier``
(serial amplifier table, see :mod:`drivers.bmcm.backend`), ``api_module`` (the module that
provides the nidaqmx API: only the real "nidaqmx", imported without the current folder on the
module path; another module, such as the test suite's stand-in, only when the environment
variable ``RIG_TESTING_ALLOW_API_MODULE=1`` is set).
"""
from __future__ import annotations

import atexit
import importlib
import os
import sys
import weakref

from drivers.interfaces import Backend, BackendSpec, DriverNotInstalledError
from drivers.ni.errors import NOT_INSTALLED, ni_call
from drivers.ni.streams import Clock, NiAnalogInput, NiAnalogOutput

#: numeric options' (low, high, low_inclusive, unit), checked with the config (drivers.registry.option_ranges)
OPTION_RANGES = {"ai_buffer_s": (0.01, 600.0, True, "s"), "ao_buffer_s": (0.01, 60.0, True, "s"),
                 "prefill_blocks": (1, 1000, True, "blocks"), "write_timeout_s": (0.01, 600.0, True, "s"),
                 "watchdog_s": (0.0, 10.0, True, "s (0 = off)")}
KNOWN_OPTIONS = {"device", "ai_buffer_s", "ao_buffer_s", "prefill_blocks", "write_timeout_s", "enable_line",
                 "amplifier", "api_module", "watchdog_s"}


REAL_API_MODULE = "nidaqmx"
#: Set to "1" (the test suite does) to let ``api_module`` name a stand-in for the nidaqmx API.
ALLOW_API_MODULE_ENV = "RIG_TESTING_ALLOW_API_MODULE"


def check_api_module(name) -> str:
    """``name`` if it may be imported as the nidaqmx API, else DriverNotInstalledError (one line):
    a config value must not be able to run arbitrary code."""
    if name == REAL_API_MODULE or (isinstance(name, str) and os.environ.get(ALLOW_API_MODULE_ENV) == "1"):
        return name
    raise DriverNotInstalledError(f"[backend.nidaqmx] api_module {str(name)[:80]!r}: only {REAL_API_MODULE!r} is "
                                  f"loaded (a stand-in needs {ALLOW_API_MODULE_ENV}=1, for tests)")


def _import_outside_cwd(name: str):
    """Import ``name`` with the current folder (``""``, ``"."`` or its path) off ``sys.path``:
    ``python -m rig`` puts it first, and a planted ``nidaqmx.py`` there must not be run."""
    cwd = os.path.realpath(os.getcwd())
    saved = list(sys.path)
    sys.path[:] = [p for p in saved if p not in ("", ".") and os.path.realpath(p) != cwd]
    try:
        return importlib.import_module(name)
    finally:
        sys.path[:] = saved


def load_api(name: str = REAL_API_MODULE):
    """The nidaqmx API module with its ``constants``, ``errors``, ``stream_readers``,
    ``stream_writers`` and ``system`` parts (``name`` checked by :func:`check_api_module`)."""
    name = check_api_module(name)
    importer = _import_outside_cwd if name == REAL_API_MODULE else importlib.import_module
    try:
        mod = importer(name)
        for part in ("constants", "errors", "stream_readers", "stream_writers", "system"):
            if not hasattr(mod, part):
                importer(f"{name}.{part}")
    except ImportError as exc:
        raise DriverNotInstalledError(f"{NOT_INSTALLED}: Python package {name!r} missing ({exc}); "
                                      "pip install nidaqmx") from None
    return mod


class DigitalLine:
    """One on-demand digital output line (the amplifier-enable relay)."""

    def __init__(self, api, line: str):
        self.api, self.line = api, line

    def __call__(self, on: bool) -> None:
        with ni_call(f"write {self.line}", self.api):
            task = self.api.Task()
            try:
                task.do_channels.add_do_chan(self.line)
                task.write(bool(on), auto_start=True)
            finally:
                task.close()


def _close_at_exit(ref) -> None:
    backend = ref()
    if backend is not None:
        backend.close()


def create(spec: BackendSpec) -> Backend:
    from drivers.bmcm.backend import make_amplifier

    opts = dict(spec.options)
    unknown = set(opts) - KNOWN_OPTIONS
    if unknown:
        raise ValueError(f"[backend.nidaqmx] unknown option(s) {sorted(unknown)} (known: {sorted(KNOWN_OPTIONS)})")
    api = load_api(opts.get("api_module", "nidaqmx"))
    device = str(opts.get("device", "Dev1"))
    clock = Clock()
    ai = NiAnalogInput(api, device, clock, buffer_s=float(opts.get("ai_buffer_s", 2.0)))
    ao = NiAnalogOutput(api, device, clock, buffer_s=float(opts.get("ao_buffer_s", 1.0)),
                        prefill_blocks=int(opts.get("prefill_blocks", 2)),
                        write_timeout_s=float(opts.get("write_timeout_s", 10.0)))
    try:
        ai.configure(spec.sample_rate_hz, spec.ai_channels)
        ao.configure(spec.sample_rate_hz, spec.ao_channels)
        line = DigitalLine(api, opts["enable_line"]) if opts.get("enable_line") else None
        if line is not None:
            line(False)
        watchdog_s = float(opts.get("watchdog_s", 0.0))
        if watchdog_s != 0.0:
            from drivers.ni.streams import physical_channel
            from drivers.ni.watchdog import OutputWatchdog

            ao.watchdog = OutputWatchdog(api, device, [physical_channel(device, ch.hardware_id, "ao")
                                                       for ch in spec.ao_channels], opts.get("enable_line"), watchdog_s)
        amplifier = make_amplifier(spec, line)
    except BaseException:
        ao.close()
        ai.close()
        raise
    backend = Backend(name="nidaqmx", ao=ao, ai=ai, amplifier=amplifier, description=f"NI-DAQmx {device}",
                      extras={"api_module": api.__name__})
    atexit.register(_close_at_exit, weakref.ref(backend))
    return backend
