"""``create(spec)`` for the bmcm USB-AD16f backend (registry name ``"bmcm"``).

Options (the rig config's ``[backend.bmcm]`` table, all optional):

- ``library_path``: LIBAD4 shared library; default: the platform's name (``libad4.so`` /
  ``libad4.dll``) on the loader's search path.
- ``device``: ``"usbbase"``, ``"usbbase:0"``, ``"usbbase:@157"`` or an index; ``serial``:
  open by serial number instead.
- ``enable_bit``: DIO2 bit (0..3) wired to the amplifier-enable relay; ``-1`` = none.
  Default 0. The bit is cleared when the backend opens and whenever it closes.
- ``run_s`` (0.05): scan run length; ``max_buffer_s`` (10): input backlog before overrun;
  ``buffer_s`` (0.5): output queue; ``underrun_ramp_s`` (0.05).
  ``max_missed_update_share`` (0.01): a second of the software-timed output with more missed D/A
  updates than this share aborts the session.
- ``amplifier``: a table for :class:`drivers.amplifier_serial.SerialAmplifier` (``port``, ...)
  when the amplifier has a serial controller; otherwise a manual amplifier with the
  configured gain and the DIO2 enable line.
"""
from __future__ import annotations

import atexit
import weakref

from drivers.bmcm.device import BmcmDevice, device_name
from drivers.bmcm.libad import load_library
from drivers.bmcm.output import BmcmAnalogOutput
from drivers.bmcm.scan import BmcmAnalogInput
from drivers.interfaces import Backend, BackendSpec, ManualAmplifier

#: numeric options' (low, high, low_inclusive, unit), checked with the config (drivers.registry.option_ranges)
OPTION_RANGES = {"run_s": (0.001, 10.0, True, "s"), "max_buffer_s": (0.1, 600.0, True, "s"),
                 "buffer_s": (0.01, 60.0, True, "s"), "underrun_ramp_s": (0.0, 5.0, True, "s"),
                 "max_missed_update_share": (0.0, 1.0, True, "")}
KNOWN_OPTIONS = {"library_path", "device", "serial", "enable_bit", "run_s", "max_buffer_s", "buffer_s",
                 "underrun_ramp_s", "amplifier", "driver", "max_missed_update_share"}


def _close_at_exit(ref) -> None:
    backend = ref()
    if backend is not None:
        backend.close()


def make_amplifier(spec: BackendSpec, set_enable_line):
    """Manual amplifier, or the serial one when ``options["amplifier"]`` is a table."""
    amp_opts = spec.options.get("amplifier")
    if isinstance(amp_opts, dict):
        from drivers.amplifier_serial import SerialAmplifier, SerialProtocol

        opts = dict(amp_opts)
        port = opts.pop("port")
        return SerialAmplifier(port, SerialProtocol.from_dict(opts), gain_a_per_v=spec.amplifier_gain_a_per_v,
                               set_enable_line=set_enable_line)
    return ManualAmplifier(spec.amplifier_gain_a_per_v, set_enable_line=set_enable_line)


def create(spec: BackendSpec) -> Backend:
    opts = dict(spec.options)
    unknown = set(opts) - KNOWN_OPTIONS
    if unknown:
        raise ValueError(f"[backend.bmcm] unknown option(s) {sorted(unknown)} (known: {sorted(KNOWN_OPTIONS)})")
    lib = load_library(opts.get("library_path"))
    name = device_name(opts.get("device"), opts.get("serial"), driver=opts.get("driver", "usbbase"))
    device = BmcmDevice(lib, name)
    try:
        bit = int(opts.get("enable_bit", 0))
        set_line = None
        if bit >= 0:
            device.set_dio2_bit(bit, False)

            def set_line(on: bool, _bit=bit) -> None:
                device.set_dio2_bit(_bit, on)

        ai = BmcmAnalogInput(device, run_s=float(opts.get("run_s", 0.05)),
                             max_buffer_s=float(opts.get("max_buffer_s", 10.0)))
        ao = BmcmAnalogOutput(device, buffer_s=float(opts.get("buffer_s", 0.5)),
                              underrun_ramp_s=float(opts.get("underrun_ramp_s", 0.05)),
                              max_missed_share=float(opts.get("max_missed_update_share", 0.01)))
        ai.configure(spec.sample_rate_hz, spec.ai_channels)
        ao.configure(spec.sample_rate_hz, spec.ao_channels)
        amplifier = make_amplifier(spec, set_line)
        info = device.info()
    except BaseException:
        device.close()
        raise
    backend = Backend(name="bmcm", ao=ao, ai=ai, amplifier=amplifier,
                      description=f"bmcm USB-AD16f {name} (LIBAD4 {info['library_version']})",
                      extras={"device_info": info, "enable_bit": bit})
    atexit.register(_close_at_exit, weakref.ref(backend))
    return backend
