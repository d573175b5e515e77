"""Hardware-timed analog input of the USB-AD16f: an endless LIBAD4 scan read by a thread.

``start`` sizes the runs with ``ad_calc_run_size`` (before allocating: an undersized
buffer corrupts memory), starts the scan (every channel with trigger mode NEVER runs until
stopped), and a thread blocks in ``ad_get_next_run_f`` for each run. Runs come grouped by
channel (all samples of the first channel, then the next, ...), channels ascending; the
thread transposes them into (n_samples, n_channels) blocks in the caller's channel order.
``stop`` always reads ``ad_stop_scan``'s result: a scan aborted because it was read too
slowly reports its error there.
"""
from __future__ import annotations

import collections
import ctypes
import threading
import time
from typing import Sequence

import numpy as np

from drivers.bmcm import libad
from drivers.bmcm.device import BmcmDevice
from drivers.bmcm.libad import AD_CHA_TYPE_ANALOG_IN, AdScanChaDesc, AdScanDesc, AdScanState, check
from drivers.interfaces import (AnalogInput, Capabilities, ChannelSpec, DaqError, DaqTimeoutError,
                                InputOverrunError)


def grouped_run_to_block(run: np.ndarray, n_channels: int, ticks: int, order: np.ndarray) -> np.ndarray:
    """One channel-grouped run (``n_channels * ticks`` floats) -> (ticks, n_channels) float64,
    columns permuted by ``order`` (scan position of each caller channel)."""
    return run[: n_channels * ticks].reshape(n_channels, ticks).T[:, order].astype(np.float64)


class BmcmAnalogInput(AnalogInput):
    """Analog inputs 1..16 of one card. ``run_s``: duration of one run (the scan granularity);
    ``max_buffer_s``: how far the application may fall behind before reads raise
    :class:`InputOverrunError`."""

    def __init__(self, device: BmcmDevice, run_s: float = 0.05, max_buffer_s: float = 10.0):
        self.device, self.lib = device, device.lib
        device.acquire()
        self.run_s, self.max_buffer_s = float(run_s), float(max_buffer_s)
        self.channels: tuple[ChannelSpec, ...] = ()
        self.sample_rate_hz = 0.0
        self._thread: threading.Thread | None = None
        self._cond = threading.Condition()
        self._blocks: collections.deque = collections.deque()
        self._buffered = 0
        self._error: Exception | None = None
        self._stop_requested = False
        self._scanning = False
        self._closed = False
        self.scan_result: int | None = None
        self._scan_stopped = False
        self.runs_read = 0

    # --- configuration -----------------------------------------------------------------
    def configure(self, sample_rate_hz: float, channels: Sequence[ChannelSpec]) -> None:
        if self._scanning:
            raise DaqError("bmcm analog input: configure while scanning")
        ids = []
        for ch in channels:
            hid = ch.hardware_id
            if isinstance(hid, bool) or not isinstance(hid, int) or not 1 <= hid <= libad.N_AI:
                raise ValueError(f"channel {ch.name!r}: hardware_id {hid!r} must be an analog input 1..{libad.N_AI}")
            ids.append(hid)
        if len(set(ids)) != len(ids) or not ids:
            raise ValueError(f"bmcm analog input: need distinct hardware ids, got {ids}")
        self.channels = tuple(channels)
        self._ranges = [libad.range_number(ch.range_v) for ch in channels]
        self._scan_order = np.argsort(ids, kind="stable")            # scan position -> caller index
        self._order = np.argsort(self._scan_order)                     # caller index -> scan position
        self._ticks = max(1, int(round(sample_rate_hz * self.run_s)))
        sd, chav = self._descriptors(sample_rate_hz)
        check("ad_calc_run_size", self.lib.ad_calc_run_size(self.device.handle, ctypes.byref(sd), len(chav), chav))
        achieved_hz = 1.0 / sd.sample_rate
        if abs(achieved_hz - sample_rate_hz) > 1e-6 * sample_rate_hz:
            raise DaqError(f"bmcm: sample rate {sample_rate_hz} Hz not available; the card's clock gives "
                           f"{achieved_hz:.6g} Hz (period {sd.sample_rate:.9g} s)")
        if sd.samples_per_run < self._ticks * len(chav) or sd.bytes_per_run < 4 * sd.samples_per_run:
            raise DaqError(f"bmcm: ad_calc_run_size gave {sd.samples_per_run} samples / {sd.bytes_per_run} bytes "
                           f"per run for {len(chav)} channels x {self._ticks} ticks")
        self._run_floats = max(sd.bytes_per_run // 4, sd.samples_per_run)
        self.sample_rate_hz = float(sample_rate_hz)

    def _descriptors(self, sample_rate_hz: float):
        sd = AdScanDesc()  # ctypes zero-fills every field
        sd.sample_rate = 1.0 / sample_rate_hz  # a period
        sd.ticks_per_run = self._ticks
        chav = (AdScanChaDesc * len(self.channels))()
        for pos, idx in enumerate(self._scan_order):
            chav[pos].cha = AD_CHA_TYPE_ANALOG_IN | self.channels[idx].hardware_id
            chav[pos].range = self._ranges[idx]
            chav[pos].store = libad.AD_STORE_DISCRETE
            chav[pos].ratio = 1
            chav[pos].trg_mode = libad.AD_TRG_NEVER
        return sd, chav

    def capabilities(self) -> Capabilities:
        return Capabilities(device=f"bmcm USB-AD16f ({self.device.name})",
                            channels=tuple(c.name for c in self.channels),
                            ranges_v=tuple(sorted(libad.AI_RANGES_V.values())), hardware_timed=True,
                            notes="LIBAD4 scan, runs grouped by channel")

    # --- streaming ---------------------------------------------------------------------
    def start(self) -> None:
        if not self.channels:
            raise DaqError("bmcm analog input: start before configure")
        sd, chav = self._descriptors(self.sample_rate_hz)
        check("ad_calc_run_size", self.lib.ad_calc_run_size(self.device.handle, ctypes.byref(sd), len(chav), chav))
        self._run_floats = max(sd.bytes_per_run // 4, sd.samples_per_run)
        self._buffer = (ctypes.c_float * self._run_floats)()
        with self._cond:
            self._blocks.clear()
            self._buffered, self._error, self._stop_requested = 0, None, False
        self.scan_result, self.runs_read, self._scan_stopped = None, 0, False
        check("ad_start_scan", self.lib.ad_start_scan(self.device.handle, ctypes.byref(sd), len(chav), chav))
        self._scanning = True
        self._thread = threading.Thread(target=self._reader, name="bmcm-scan", daemon=True)
        self._thread.start()

    def _reader(self) -> None:
        state, run = AdScanState(), ctypes.c_uint32()
        n, view = len(self.channels), np.ctypeslib.as_array(self._buffer)
        limit = int(self.max_buffer_s * self.sample_rate_hz)
        while True:
            rc = self.lib.ad_get_next_run_f(self.device.handle, ctypes.byref(state), ctypes.byref(run), self._buffer)
            if self._stop_requested:
                return
            error = None
            if rc != 0:
                result = self._stop_scan()
                error = libad.error_for(f"ad_get_next_run_f (run {self.runs_read}; ad_stop_scan result {result})",
                                        result or rc)
            elif run.value != self.runs_read:
                error = InputOverrunError(f"bmcm: scan delivered run {run.value}, expected {self.runs_read}: "
                                          "samples were lost")
            with self._cond:
                if error is None and self._buffered + self._ticks > limit:
                    error = InputOverrunError(f"bmcm: application fell {self.max_buffer_s} s behind the scan")
                if error is not None:
                    self._error = error
                    self._cond.notify_all()
                    return
                self._blocks.append(grouped_run_to_block(view, n, self._ticks, self._order))
                self._buffered += self._ticks
                self.runs_read += 1
                self._cond.notify_all()

    def read(self, n_samples: int, timeout_s: float = 10.0) -> np.ndarray:
        if not self._scanning and self._error is None:
            raise DaqError("bmcm analog input: read before start")
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._buffered < n_samples:
                if self._error is not None:
                    raise self._error
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DaqTimeoutError(f"bmcm: {n_samples} samples not available within {timeout_s} s "
                                          f"({self._buffered} buffered)")
                self._cond.wait(left)
            parts, need = [], n_samples
            while need:
                block = self._blocks[0]
                if len(block) <= need:
                    parts.append(self._blocks.popleft())
                    need -= len(block)
                else:
                    parts.append(block[:need])
                    self._blocks[0] = block[need:]
                    need = 0
            self._buffered -= n_samples
        return np.concatenate(parts) if parts else np.zeros((0, len(self.channels)))

    def _stop_scan(self) -> int:
        """``ad_stop_scan`` once per scan; its result (0 or the error that aborted the scan) is kept."""
        if self._scan_stopped:
            return self.scan_result or 0
        self._scan_stopped = True
        result = ctypes.c_int32(0)
        rc = self.lib.ad_stop_scan(self.device.handle, ctypes.byref(result))
        self.scan_result = int(result.value) if rc == 0 else int(rc)
        return self.scan_result

    def stop(self) -> None:
        if not self._scanning:
            return
        self._scanning = False
        self._stop_requested = True
        try:
            result = self._stop_scan()
            if result and self._error is None:
                self._error = libad.error_for("ad_stop_scan (scan result)", result)
        except Exception as exc:  # noqa: BLE001 - stop never raises
            self._error = self._error or exc
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.stop()
        self.device.release()
