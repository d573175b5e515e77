"""One opened USB-AD16f: handle, device and range information, the DIO2 output bits.

The device name is LIBAD4's: ``"usbbase"`` (first card), ``"usbbase:N"`` (N-th card),
``"usbbase:@SERIAL"`` (by serial number). LIBAD4 functions are thread-safe, so the scan
thread and the output thread share one handle.
"""
from __future__ import annotations

import ctypes
import re
import threading
from dataclasses import dataclass

from drivers.bmcm import libad
from drivers.bmcm.libad import (AD_CHA_TYPE_ANALOG_IN, AD_CHA_TYPE_ANALOG_OUT, AD_CHA_TYPE_DIGITAL_IO, check)

_NAME = re.compile(r"^[a-z0-9_]+(:(\d+|@\d+))?$")


@dataclass(frozen=True)
class RangeInfo:
    """One range of one channel as LIBAD4 reports it: ``min_v``, ``max_v``, ``resolution_v``."""

    channel: str
    range_number: int
    min_v: float
    max_v: float
    resolution_v: float


def device_name(device: str | int | None = None, serial: int | str | None = None, driver: str = "usbbase") -> str:
    """LIBAD4 device string from a name, an index or a serial number."""
    if serial not in (None, ""):
        return f"{driver}:@{int(serial)}"
    if device in (None, ""):
        return driver
    if isinstance(device, int):
        return f"{driver}:{device}"
    if not _NAME.match(str(device)):
        raise ValueError(f"bad bmcm device name {device!r} (expected e.g. 'usbbase', 'usbbase:0', 'usbbase:@157')")
    return str(device)


class BmcmDevice:
    """An opened card. ``close`` is idempotent and never raises."""

    def __init__(self, lib: ctypes.CDLL, name: str = "usbbase"):
        self.lib, self.name = lib, name
        adh = lib.ad_open(name.encode())
        if adh < 0:
            raise libad.error_for(f"ad_open({name!r})", libad.last_os_error())
        self.handle = int(adh)
        self._dio_lock = threading.Lock()
        self._dio2_mask = 0
        self._users = 0
        self.closed = False

    def acquire(self) -> None:
        """Register a user (stream); the handle closes when the last one releases it."""
        self._users += 1

    def release(self) -> None:
        self._users -= 1
        if self._users <= 0:
            self.close()

    # --- information -------------------------------------------------------------------
    def library_version(self) -> str:
        v = int(self.lib.ad_get_version())
        return f"{v >> 24}.{(v >> 16) & 0xff}.{(v >> 8) & 0xff}.{v & 0xff}"

    def range_info(self, cha: int, range_number: int) -> RangeInfo:
        buf = ctypes.create_string_buffer(libad.RANGE_INFO_BUFFER_BYTES)
        check(f"ad_get_range_info(cha=0x{cha:08x}, range={range_number})",
              self.lib.ad_get_range_info(self.handle, cha, range_number, buf))
        lo, hi, res = (ctypes.c_double * 3).from_buffer(buf)
        kind = "AI" if cha & 0xff000000 == AD_CHA_TYPE_ANALOG_IN else "AO"
        return RangeInfo(f"{kind}{cha & 0xffffff}", range_number, lo, hi, res)

    def info(self) -> dict:
        """Device, library and the ranges of AI1 and AO1 (JSON-able)."""
        ranges = [self.range_info(AD_CHA_TYPE_ANALOG_IN | 1, n) for n in libad.AI_RANGES_V]
        ranges.append(self.range_info(AD_CHA_TYPE_ANALOG_OUT | 1, 0))
        return {"device": self.name, "library_version": self.library_version(),
                "analog_inputs": libad.N_AI, "analog_outputs": libad.N_AO,
                "ranges": [{"channel": r.channel, "range": r.range_number, "min_v": r.min_v, "max_v": r.max_v,
                            "resolution_v": r.resolution_v} for r in ranges]}

    # --- digital outputs (DIO2: 4 output bits) -----------------------------------------
    def set_dio2_bit(self, bit: int, on: bool) -> None:
        if not 0 <= bit < libad.N_DIO2_BITS:
            raise ValueError(f"DIO2 has bits 0..{libad.N_DIO2_BITS - 1}, not {bit}")
        with self._dio_lock:
            if self.closed:
                if on:
                    raise libad.LibadError(f"ad_discrete_out(DIO2 bit {bit}) after ad_close", 9)
                return  # close cleared every DIO2 bit
            mask = (self._dio2_mask | (1 << bit)) if on else (self._dio2_mask & ~(1 << bit))
            check(f"ad_discrete_out(DIO2, 0x{mask:x})",
                  self.lib.ad_discrete_out(self.handle, AD_CHA_TYPE_DIGITAL_IO | 2, 0, mask))
            self._dio2_mask = mask

    def close(self) -> None:
        if self.closed:
            return
        with self._dio_lock:
            self.closed = True
            try:  # outputs of the card may outlive the handle: leave the enable line low
                if self._dio2_mask:
                    self.lib.ad_discrete_out(self.handle, AD_CHA_TYPE_DIGITAL_IO | 2, 0, 0)
            except Exception:  # noqa: BLE001
                pass
        try:
            self.lib.ad_close(self.handle)
        except Exception:  # noqa: BLE001 - close never raises
            pass
