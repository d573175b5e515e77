"""ctypes boundary to bmcm's LIBAD4 (``libad4.so`` / ``libad4.dll``): constants, the exact
struct layouts of the 4.5 headers (x86-64), library lookup and checked calls.

Every LIBAD4 call returns 0 or an OS error code (``ad_open`` returns -1 and leaves the code
in errno / GetLastError). :func:`check` turns a failure into :class:`LibadError` (or one of
its subclasses mapped onto the project's exceptions) carrying the failing call, the code
and the operating system's text for it.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
import sys
from pathlib import Path

from drivers.interfaces import (DaqError, DaqTimeoutError, DeviceLostError, DriverNotInstalledError,
                                InputOverrunError)

# channel types (cha = type | id)
AD_CHA_TYPE_ANALOG_IN = 0x01000000
AD_CHA_TYPE_ANALOG_OUT = 0x02000000
AD_CHA_TYPE_DIGITAL_IO = 0x03000000
AD_CHA_TYPE_COUNTER = 0x08000000
AD_STORE_DISCRETE = 1
AD_TRG_NONE = 0
AD_TRG_NEVER = 0xFF
AD_SF_SCANNING = 0x00000001
AD_SF_SAMPLES = 0x00010000

#: USB-AD16f input ranges by range number (+/- volts) and the output range 0.
AI_RANGES_V = {0: 1.024, 1: 2.048, 2: 5.12, 3: 10.24}
AO_RANGES_V = {0: 10.24}
N_AI, N_AO, N_DIO2_BITS = 16, 2, 4


class AdScanChaDesc(ctypes.Structure):
    """``struct ad_scan_cha_desc`` (64 bytes)."""

    _fields_ = [("cha", ctypes.c_int32), ("range", ctypes.c_int32), ("store", ctypes.c_int32),
                ("ratio", ctypes.c_int32), ("zero", ctypes.c_uint32), ("trg_mode", ctypes.c_uint8),
                ("alarm_mode", ctypes.c_uint8), ("res", ctypes.c_uint8 * 2), ("trg_par", ctypes.c_uint32 * 2),
                ("samples_per_run", ctypes.c_int32), ("alarm_par", ctypes.c_uint32 * 2),
                ("res2", ctypes.c_uint32 * 5)]


class AdScanDesc(ctypes.Structure):
    """``struct ad_scan_desc`` (96 bytes); ``sample_rate`` is a *period* in seconds."""

    _fields_ = [("sample_rate", ctypes.c_double), ("clock_rate", ctypes.c_double),
                ("prehist", ctypes.c_uint64), ("posthist", ctypes.c_uint64),
                ("ticks_per_run", ctypes.c_uint32), ("bytes_per_run", ctypes.c_uint32),
                ("samples_per_run", ctypes.c_uint32), ("flags", ctypes.c_uint32),
                ("res", ctypes.c_uint32 * 12)]


class AdScanState(ctypes.Structure):
    """``struct ad_scan_state`` (16 bytes)."""

    _fields_ = [("flags", ctypes.c_int32), ("runs_pending", ctypes.c_int32), ("posthist", ctypes.c_int64)]


STRUCT_SIZES = {"ad_scan_cha_desc": 64, "ad_scan_desc": 96, "ad_scan_state": 16}
for _cls, _name in ((AdScanChaDesc, "ad_scan_cha_desc"), (AdScanDesc, "ad_scan_desc"), (AdScanState, "ad_scan_state")):
    assert ctypes.sizeof(_cls) == STRUCT_SIZES[_name], _name

#: Size of the (zeroed) buffer handed to ``ad_get_range_info``; its layout beyond the leading
#: ``double min, max, res`` is unconfirmed, so the buffer is oversized and only those are read.
RANGE_INFO_BUFFER_BYTES = 256

_U32, _I32, _U64 = ctypes.c_uint32, ctypes.c_int32, ctypes.c_uint64
SIGNATURES = {
    "ad_open": (_I32, [ctypes.c_char_p]),
    "ad_close": (_I32, [_I32]),
    "ad_get_version": (_U32, []),
    "ad_get_range_info": (_I32, [_I32, _I32, _I32, ctypes.c_void_p]),
    "ad_discrete_in": (_I32, [_I32, _I32, _I32, ctypes.POINTER(_U32)]),
    "ad_discrete_out": (_I32, [_I32, _I32, _I32, _U32]),
    "ad_discrete_outv": (_I32, [_I32, _I32, ctypes.POINTER(_I32), ctypes.POINTER(_U64), ctypes.POINTER(_U64)]),
    "ad_calc_run_size": (_I32, [_I32, ctypes.POINTER(AdScanDesc), _U32, ctypes.POINTER(AdScanChaDesc)]),
    "ad_start_scan": (_I32, [_I32, ctypes.POINTER(AdScanDesc), _U32, ctypes.POINTER(AdScanChaDesc)]),
    "ad_get_next_run_f": (_I32, [_I32, ctypes.POINTER(AdScanState), ctypes.POINTER(_U32), ctypes.POINTER(ctypes.c_float)]),
    "ad_poll_scan_state": (_I32, [_I32, ctypes.POINTER(AdScanState)]),
    "ad_stop_scan": (_I32, [_I32, ctypes.POINTER(_I32)]),
}


class LibadError(DaqError):
    """A failed LIBAD4 call: ``call`` (function and arguments), ``code`` (OS error number)."""

    def __init__(self, call: str, code: int):
        self.call, self.code = call, int(code)
        super().__init__(f"LIBAD4 {call} failed: [{errno.errorcode.get(self.code, 'error')} {self.code}] "
                         f"{os.strerror(self.code)}")


class LibadDeviceLostError(LibadError, DeviceLostError):
    pass


class LibadOverrunError(LibadError, InputOverrunError):
    pass


class LibadTimeoutError(LibadError, DaqTimeoutError):
    pass


_LOST = {errno.ENODEV, errno.ENXIO, errno.EIO, errno.ESHUTDOWN, getattr(errno, "ENOLINK", -1)}
_OVERRUN = {errno.ENOBUFS, errno.EOVERFLOW}
_TIMEOUT = {errno.ETIMEDOUT}
if sys.platform == "win32":  # GetLastError codes
    _LOST |= {1167, 31, 21, 433}  # DEVICE_NOT_CONNECTED, GEN_FAILURE, NOT_READY, NO_SUCH_DEVICE
    _OVERRUN |= {111}  # BUFFER_OVERFLOW
    _TIMEOUT |= {1460, 121}  # TIMEOUT, SEM_TIMEOUT


def error_for(call: str, code: int) -> LibadError:
    """The exception for OS error ``code`` returned by ``call``."""
    cls = (LibadDeviceLostError if code in _LOST else LibadOverrunError if code in _OVERRUN
           else LibadTimeoutError if code in _TIMEOUT else LibadError)
    return cls(call, code)


def check(call: str, rc: int) -> None:
    """Raise for a non-zero return code (``-1`` means: look at errno)."""
    if rc != 0:
        raise error_for(call, last_os_error() if rc == -1 else rc)


def last_os_error() -> int:
    code = ctypes.get_last_error() if sys.platform == "win32" else ctypes.get_errno()
    return code or errno.EIO


def platform_library_names() -> list[str]:
    """File names tried when no path is configured, most specific first."""
    if sys.platform == "win32":
        return ["libad4.dll"]
    if sys.platform == "darwin":
        return ["libad4.dylib"]
    found = ctypes.util.find_library("ad4")
    return [n for n in (found, "libad4.so", "libad4.so.4") if n]


def load_library(library_path: str | os.PathLike | None = None) -> ctypes.CDLL:
    """Load LIBAD4 from ``library_path`` or by the platform's name, with argtypes set.

    Raises :class:`DriverNotInstalledError` naming what was tried when it cannot be loaded
    (missing, or built for another architecture: the 4.x Linux SDK was 32-bit)."""
    if library_path:
        path = Path(library_path).expanduser()
        if not path.exists():
            raise DriverNotInstalledError(f"bmcm LIBAD4 not found at {path} ([backend.bmcm] library_path)")
        candidates = [str(path)]
    else:
        candidates = platform_library_names()
    problems = []
    for name in candidates:
        try:
            lib = ctypes.CDLL(name, use_errno=True, use_last_error=True)
        except OSError as exc:
            problems.append(f"{name}: {exc}")
            continue
        missing = [f for f in SIGNATURES if not hasattr(lib, f)]
        if missing:
            problems.append(f"{name}: not LIBAD4 (missing {', '.join(missing)})")
            continue
        for fname, (restype, argtypes) in SIGNATURES.items():
            fn = getattr(lib, fname)
            fn.restype, fn.argtypes = restype, argtypes
        return lib
    raise DriverNotInstalledError(
        "bmcm LIBAD4 library not installed or not loadable (the SDK cannot be shipped: install it from bmcm, "
        "or set [backend.bmcm] library_path); tried " + "; ".join(problems))


def volts_to_raw(volts, range_v: float):
    """Volts -> LIBAD raw 32-bit values (0 = -range, 0x80000000 = 0 V, 0xFFFFFFFF = +range).

    ``volts``: array-like; values beyond the range are clipped. Returns uint64 array."""
    import numpy as np

    x = np.floor((np.asarray(volts, dtype=float) + range_v) / (2.0 * range_v) * 2.0 ** 32 + 0.5)
    return np.clip(x, 0, 2 ** 32 - 1).astype(np.uint64)


def raw_to_volts(raw, range_v: float):
    """Inverse of :func:`volts_to_raw` (float64 array)."""
    import numpy as np

    return -range_v + np.asarray(raw, dtype=np.float64) * (2.0 * range_v / 2.0 ** 32)


def range_number(range_v: float, table: dict[int, float] = AI_RANGES_V) -> int:
    """Smallest range number whose span covers +/- ``range_v`` (1e-6 relative slack)."""
    for number, span in sorted(table.items(), key=lambda kv: kv[1]):
        if span >= range_v * (1 - 1e-6):
            return number
    raise ValueError(f"range +/-{range_v} V exceeds the card's largest range +/-{max(table.values())} V")
