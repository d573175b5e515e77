"""A shaker power amplifier with a serial controller (pyserial), behind :class:`Amplifier`.

Line protocol (every command and reply is configurable; the defaults below are a plain
SCPI-like set, since the YE587x remote interface is unconfirmed)::

    host -> amp                 amp -> host          checked against
    *IDN?<CR><LF>               <identity><CR><LF>   identify_reply   (regex)
    GAIN 0.1000<CR><LF>         OK<CR><LF>           ok_reply         (gain in A/V)
    OUT ON<CR><LF>              OK<CR><LF>           ok_reply
    OUT OFF<CR><LF>             OK<CR><LF>           ok_reply
    OUT?<CR><LF>                ON|OFF<CR><LF>       status_reply     (group 1 == status_on)

Each command waits ``timeout_s`` for a reply ending in the terminator; no reply is a
:class:`AmplifierTimeoutError`, a reply that does not match is an
:class:`AmplifierProtocolError` ("garbled"); both are retried ``retries`` times after
flushing the input. ``enable`` confirms the state with the status query. ``disable``
never raises: it drops the DAQ enable line (if wired), sends the off command, confirms it,
and is also run at interpreter exit and on ``close``, so the amplifier is never left on.
"""
from __future__ import annotations

import atexit
import re
import threading
import weakref
from dataclasses import asdict, dataclass, fields

from drivers.interfaces import Amplifier, DaqError, DaqTimeoutError


class AmplifierProtocolError(DaqError):
    kind = "amplifier"


class AmplifierTimeoutError(DaqTimeoutError):
    kind = "amplifier-timeout"


@dataclass(frozen=True)
class SerialProtocol:
    """The configurable line protocol (``[backend.<name>.amplifier]`` table keys)."""

    baudrate: int = 9600
    terminator: str = "\r\n"
    timeout_s: float = 0.5
    retries: int = 1
    identify_cmd: str = "*IDN?"
    identify_reply: str = r"^\S.*$"
    gain_cmd: str = "GAIN {gain_a_per_v:.4f}"
    enable_cmd: str = "OUT ON"
    disable_cmd: str = "OUT OFF"
    ok_reply: str = r"^OK$"
    status_cmd: str = "OUT?"
    status_reply: str = r"^(ON|OFF)$"
    status_on: str = "ON"

    @classmethod
    def from_dict(cls, data: dict) -> "SerialProtocol":
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"amplifier protocol: unknown key(s) {sorted(unknown)} (known: {sorted(known)})")
        proto = cls(**data)
        for key in ("identify_reply", "ok_reply", "status_reply"):
            try:
                re.compile(getattr(proto, key))
            except re.error as exc:
                raise ValueError(f"amplifier protocol: {key} is not a valid regex: {exc}") from None
        if proto.timeout_s <= 0 or proto.retries < 0 or not proto.terminator:
            raise ValueError("amplifier protocol: need timeout_s > 0, retries >= 0 and a terminator")
        return proto

    def as_dict(self) -> dict:
        return asdict(self)


def _disable_at_exit(ref) -> None:
    amp = ref()
    if amp is not None:
        amp.close()


class SerialAmplifier(Amplifier):
    """``port``: a device path ("/dev/ttyUSB0", "COM3") or a pyserial URL ("socket://host:4001")."""

    def __init__(self, port: str, protocol: SerialProtocol = SerialProtocol(), gain_a_per_v: float = 1.0,
                 set_enable_line=None):
        import serial

        self.port, self.protocol, self.gain_a_per_v = port, protocol, float(gain_a_per_v)
        self._set_line = set_enable_line
        self._lock = threading.Lock()
        self._enabled = False
        self.last_disable_error: str | None = None
        try:
            self._ser = serial.serial_for_url(port, baudrate=protocol.baudrate, timeout=protocol.timeout_s,
                                              write_timeout=protocol.timeout_s)
        except (serial.SerialException, ValueError) as exc:
            raise DaqError(f"amplifier: cannot open serial port {port!r}: {exc}") from None
        self._closed = False
        try:
            self.identity = self.transact(protocol.identify_cmd, protocol.identify_reply).group(0)
            if set_enable_line is not None:  # safe state first: interlock open, output off
                set_enable_line(False)
            self._send_off()
            if protocol.gain_cmd:
                self.transact(protocol.gain_cmd.format(gain_a_per_v=self.gain_a_per_v), protocol.ok_reply)
        except BaseException:
            self._ser.close()
            self._closed = True
            raise
        atexit.register(_disable_at_exit, weakref.ref(self))

    # --- protocol -------------------------------------------------------------------------
    def _exchange(self, command: str, expect: str) -> re.Match:
        term = self.protocol.terminator.encode()
        self._ser.write(command.encode("ascii") + term)
        self._ser.flush()
        raw = self._ser.read_until(term)
        if not raw.endswith(term):
            raise AmplifierTimeoutError(f"amplifier on {self.port}: no reply to {command!r} within "
                                        f"{self.protocol.timeout_s} s" + (f" (partial {raw!r})" if raw else ""))
        text = raw[:-len(term)].decode("ascii", errors="replace").strip()
        m = re.match(expect, text)
        if m is None:
            raise AmplifierProtocolError(f"amplifier on {self.port}: garbled reply {raw!r} to {command!r} "
                                         f"(expected /{expect}/)")
        return m

    def transact(self, command: str, expect: str) -> re.Match:
        """Send one command, return the checked reply (retried after timeouts / garbled replies)."""
        with self._lock:
            for attempt in range(self.protocol.retries + 1):
                try:
                    return self._exchange(command, expect)
                except (AmplifierTimeoutError, AmplifierProtocolError):
                    if attempt == self.protocol.retries:
                        raise
                    self._ser.reset_input_buffer()
        raise AssertionError("unreachable")

    def query_enabled(self) -> bool:
        m = self.transact(self.protocol.status_cmd, self.protocol.status_reply)
        return (m.group(1) if m.groups() else m.group(0)) == self.protocol.status_on

    def _send_off(self) -> None:
        self.transact(self.protocol.disable_cmd, self.protocol.ok_reply)
        if self.query_enabled():
            raise AmplifierProtocolError(f"amplifier on {self.port}: still on after {self.protocol.disable_cmd!r}")

    # --- Amplifier ----------------------------------------------------------------------
    def enable(self) -> None:
        if self._closed:
            raise DaqError("amplifier: enable after close")
        try:
            if self._set_line is not None:
                self._set_line(True)
            self.transact(self.protocol.enable_cmd, self.protocol.ok_reply)
            if not self.query_enabled():
                raise AmplifierProtocolError(f"amplifier on {self.port}: reports off after {self.protocol.enable_cmd!r}")
            self._enabled = True
        except BaseException:
            self.disable()
            raise

    def disable(self) -> None:
        """Never raises; ``last_disable_error`` says what failed, ``enabled`` stays True only if
        neither the enable line nor the serial command could switch the amplifier off."""
        errors, line_off = [], False
        if self._set_line is not None:
            try:
                self._set_line(False)
                line_off = True
            except Exception as exc:  # noqa: BLE001
                errors.append(f"enable line: {exc}")
        serial_off = False
        if not self._closed:
            try:
                self._send_off()
                serial_off = True
            except Exception as exc:  # noqa: BLE001
                errors.append(f"serial: {exc}")
        self.last_disable_error = "; ".join(errors) or None
        if line_off or serial_off or not self._enabled:
            self._enabled = False

    @property
    def enabled(self) -> bool:
        return self._enabled

    def close(self) -> None:
        if self._closed:
            return
        self.disable()
        self._closed = True
        try:
            self._ser.close()
        except Exception:  # noqa: BLE001
            pass
