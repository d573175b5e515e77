"""NI-DAQmx errors -> the project's exceptions (:mod:`drivers.interfaces`).

``nidaqmx.errors.DaqNotFoundError`` (the Python package is there, the NI driver is not)
becomes :class:`DriverNotInstalledError` "NI-DAQmx driver not installed"; the stream
error codes map as below; any other ``nidaqmx.errors.DaqError`` becomes a plain
:class:`DaqError`. The NI message and code are always kept in the text.
"""
from __future__ import annotations

from drivers.interfaces import (DaqError, DaqTimeoutError, DeviceLostError, DriverNotInstalledError,
                                InputOverrunError, OutputUnderrunError)

#: -200290 non-regenerating output ran out of data; -200621 / -200016 / -200018 output underflow
UNDERRUN_CODES = frozenset({-200290, -200621, -200016, -200018})
#: -200279 input buffer overwritten (application too slow); -200361 / -200010 input FIFO overflow
OVERRUN_CODES = frozenset({-200279, -200361, -200010})
#: -200284 read timeout; -200292 / -200293 write timeout
TIMEOUT_CODES = frozenset({-200284, -200292, -200293})

#: -200045 the device was removed (USB unplugged, PXI chassis off)
LOST_CODES = frozenset({-200045})

NOT_INSTALLED = "NI-DAQmx driver not installed"


def class_for_code(code: int) -> type[DaqError]:
    if code in UNDERRUN_CODES:
        return OutputUnderrunError
    if code in OVERRUN_CODES:
        return InputOverrunError
    if code in TIMEOUT_CODES:
        return DaqTimeoutError
    if code in LOST_CODES:
        return DeviceLostError
    return DaqError


def translate(exc: BaseException, call: str, api) -> BaseException:
    """The project exception for an exception raised by ``api`` (the nidaqmx module) in ``call``;
    anything that is not an NI error is returned unchanged."""
    errors = api.errors
    if isinstance(exc, errors.DaqNotFoundError):
        return DriverNotInstalledError(f"{NOT_INSTALLED} ({call}: {exc}); install NI-DAQmx from ni.com")
    if isinstance(exc, errors.DaqError):
        code = int(exc.error_code)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        new = class_for_code(code)(f"NI-DAQmx {call} failed: error {code}: {first}")
        new.ni_error_code = code
        written = getattr(exc, "samps_per_chan_written", None)
        if written is not None:
            new.samples_written = int(written)
        return new
    if isinstance(exc, errors.Error):
        return DaqError(f"NI-DAQmx {call} failed: {exc}")
    return exc


class ni_call:
    """Context manager translating NI errors raised inside it: ``with ni_call("read", api): ...``."""

    def __init__(self, call: str, api):
        self.call, self.api = call, api

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc is None:
            return False
        new = translate(exc, self.call, self.api)
        if new is exc:
            return False
        raise new from exc
