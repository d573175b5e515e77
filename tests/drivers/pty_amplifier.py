"""A simulated shaker amplifier behind a pseudo-terminal (os.openpty), speaking the default
protocol of drivers.amplifier_serial. ``mode``: "normal", "silent" (never replies),
"garbled" (replies with noise), "garble_once" (first reply noise, then normal),
"stuck_on" (ignores OUT OFF)."""
from __future__ import annotations

import os
import select
import threading
import tty


class PtyAmplifier:
    def __init__(self, mode: str = "normal", identity: str = "SIM-YE587x,0001"):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.port = os.ttyname(self.slave)
        self.mode, self.identity = mode, identity
        self.output_on, self.gain, self.log = False, None, []
        self._stop = False
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _reply(self, text: str) -> None:
        if self.mode == "silent":
            return
        if self.mode in ("garbled", "garble_once"):
            if self.mode == "garble_once":
                self.mode = "normal"
            os.write(self.master, b"\xff\x13#?!\r\n")
            return
        os.write(self.master, text.encode() + b"\r\n")

    def _handle(self, line: str) -> None:
        self.log.append(line)
        if line == "*IDN?":
            self._reply(self.identity)
        elif line.startswith("GAIN "):
            self.gain = float(line.split()[1])
            self._reply("OK")
        elif line == "OUT ON":
            self.output_on = True
            self._reply("OK")
        elif line == "OUT OFF":
            if self.mode != "stuck_on":
                self.output_on = False
            self._reply("OK")
        elif line == "OUT?":
            self._reply("ON" if self.output_on else "OFF")
        else:
            self._reply("ERR")

    def _serve(self) -> None:
        buf = b""
        while not self._stop:
            r, _, _ = select.select([self.master], [], [], 0.05)
            if not r:
                continue
            try:
                chunk = os.read(self.master, 1024)
            except OSError:
                return
            buf += chunk
            while b"\r\n" in buf:
                line, buf = buf.split(b"\r\n", 1)
                self._handle(line.decode(errors="replace"))

    def close(self) -> None:
        self._stop = True
        self._thread.join(1.0)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
