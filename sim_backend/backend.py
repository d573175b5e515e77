"""The simulated rig (digital twin) behind the :mod:`drivers.interfaces` API.

One :class:`SimRig` plays the DAQ card, the amplifier, the shakers, the scale model and
the accelerometers. The analog output feeds a bounded FIFO (the card's output buffer);
the analog input consumes it sample for sample, converts the held volts into shaker
forces, advances the twin plant by exact ZOH (:mod:`sim_backend.plant`) and returns the
accelerometer voltages (sensitivity, noise floor, range clipping, ADC resolution) and
the loopback of the drive. Virtual clock by default (as fast as it can); with
``spec.realtime`` the D/A plays by the wall clock from the input's start (the output buffer
frees its room as it plays, whether or not the input has read the samples back yet), the input
returns each block no earlier than its wall-clock time, and an output buffer played empty is an
underrun, as on hardware.

Backend options (``[backend.sim]`` in the rig config): ``noise_v_rms`` (default 2e-5),
``resolution_bits`` (16), ``output_buffer_s`` (0.5), ``fidelity`` ("model", the code default:
the overlay model itself, the fast option for signal-chain tests; "independent": the independent
twin of :mod:`sim_backend.independent_twin`, what the default simulated rig runs), ``unit``
("nominal" or an integer seed: which physical rig, :mod:`sim_backend.rig_units`; hidden truth),
``perturb`` (``{name = factor}`` on top of the unit, for tests and what-if studies), ``hardware``
(the ``[backend.sim.hardware]`` table: shaker, base, sensor masses), ``faults`` (list of tables,
see :mod:`sim_backend.faults`).
"""
from __future__ import annotations

import threading
import time
from collections import deque

import numpy as np

from drivers import units
from drivers.interfaces import (AnalogInput, AnalogOutput, Backend, BackendSpec, Capabilities, DaqTimeoutError,
                                DeviceLostError, InputOverrunError, ManualAmplifier, OutputUnderrunError,
                                is_loopback, loopback_output)
from sim_backend.faults import FaultInjector, parse_faults
from sim_backend.plant import ZohPlant
from sim_backend.rig_units import draw, parse_unit, with_perturbation

AI_RANGES_V = (1.024, 2.048, 5.12, 10.24)
KNOWN_OPTIONS = {"noise_v_rms", "resolution_bits", "output_buffer_s", "fidelity", "faults", "unit", "perturb",
                 "hardware"}
#: numeric options' (low, high, low_inclusive, unit), checked with the config (drivers.registry.option_ranges)
OPTION_RANGES = {"noise_v_rms": (0.0, 1.0, True, "V"), "resolution_bits": (8, 32, True, "bits"),
                 "output_buffer_s": (0.01, 60.0, True, "s")}
FIDELITIES = ("model", "independent")
FORCE_LOCATIONS = ("force:shaker_front", "force:shaker_rear")  # stinger force on each bogie, N
CURRENT_LOCATIONS = ("current:shaker_front", "current:shaker_rear")  # coil current, A (independent twin)
#: the control transducers' input locations as the independent twin names its outputs
TWIN_LOCATION = {"force:shaker_front": "shaker_front_force", "force:shaker_rear": "shaker_rear_force",
                 "current:shaker_front": "shaker_front_current", "current:shaker_rear": "shaker_rear_current"}


def model_state_space(model, locations: list[str], newton_per_volt: float):
    """Continuous state space of the overlay model from drive volts to the given outputs.

    ``model``: a built ``analysis.scale_model.ScaleModel`` (passed in by the caller: this package
    never imports ``analysis``).
    Disconnected DOFs (no stiffness, damping or force: the free carbody x without rods)
    are removed; their response is identically zero. Returns A, B, C, D with outputs in
    the order of ``locations`` (accelerations m/s^2, displacements m).
    """
    am = model.model
    keep = [i for i in range(len(am.dofs))
            if np.any(am.K[i]) or np.any(am.C[i]) or np.any(am.Bf[i])]
    M, K, C, Bf = am.M[np.ix_(keep, keep)], am.K[np.ix_(keep, keep)], am.C[np.ix_(keep, keep)], am.Bf[keep]
    n = len(keep)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    B = np.vstack([np.zeros((n, Bf.shape[1])), Minv @ Bf]) * newton_per_volt
    rows_c, rows_d = [], []
    for loc in locations:
        if loc in FORCE_LOCATIONS:  # the overlay model's shakers are ideal: force = N/V x drive
            rows_c.append(np.zeros(2 * n))
            rows_d.append(np.eye(Bf.shape[1])[FORCE_LOCATIONS.index(loc)] * newton_per_volt)
            continue
        out = model.outputs[loc] if loc in model.outputs else model.station_output(float(loc.split("@")[1]))
        row = out.row[keep]
        if out.quantity == "acceleration":
            rows_c.append(np.concatenate([-row @ Minv @ K, -row @ Minv @ C]))
            rows_d.append(row @ Minv @ Bf * newton_per_volt)
        else:
            rows_c.append(np.concatenate([row, np.zeros(n)]))
            rows_d.append(np.zeros(Bf.shape[1]))
    return A, B, np.array(rows_c).reshape(len(locations), 2 * n), np.array(rows_d).reshape(len(locations), -1)


class SimRig:
    """Shared state of the simulated card: output FIFO, clock, twin plant and sensors."""

    def __init__(self, spec: BackendSpec):
        unknown = set(spec.options) - KNOWN_OPTIONS
        if unknown:
            raise ValueError(f"[backend.sim] unknown option {sorted(unknown)[0]!r} (known: {', '.join(sorted(KNOWN_OPTIONS))})")
        self.spec = spec
        self.fs = spec.sample_rate_hz
        self.noise_v_rms = float(spec.options.get("noise_v_rms", 2e-5))
        self.resolution_bits = int(spec.options.get("resolution_bits", 16))
        self.capacity = max(1, int(float(spec.options.get("output_buffer_s", 0.5)) * self.fs))
        self.fidelity = spec.options.get("fidelity", "model")
        if self.fidelity not in FIDELITIES:
            raise ValueError(f"[backend.sim] fidelity = {self.fidelity!r}: must be one of {', '.join(FIDELITIES)}")
        # the overlay model, built by the caller (rig.setup); needed only by fidelity "model"
        self.model = spec.model if hasattr(spec.model, "outputs") else None
        if self.fidelity == "model" and self.model is None:
            raise ValueError("simulated rig: fidelity \"model\" needs the built scale model in BackendSpec.model")
        self.newton_per_volt = spec.amplifier_gain_a_per_v * spec.shaker_force_constant_n_per_a
        ao_names = [c.name for c in spec.ao_channels]
        self.sensor_idx, self.loop_idx, locations = [], [], []
        for i, ch in enumerate(spec.ai_channels):
            if is_loopback(ch.location):
                self.loop_idx.append((i, ao_names.index(loopback_output(ch.location))))
            else:
                if (self.fidelity == "model" and ch.location not in self.model.outputs
                        and not ch.location.startswith("carbody_z@") and ch.location not in FORCE_LOCATIONS):
                    raise ValueError(f"simulated rig: channel {ch.name!r} location {ch.location!r} is not a model "
                                     f"output (known: {', '.join(self.model.outputs)}, carbody_z@X, "
                                     f"{', '.join(FORCE_LOCATIONS)})")
                self.sensor_idx.append(i)
                locations.append(ch.location if self.fidelity == "model" else TWIN_LOCATION.get(ch.location, ch.location))
        self.plant = self._make_plant(locations)
        # the plant's outputs are SI: volts = SI value * (volts per SI unit) of each sensor's unit
        self.sensitivity = np.array([units.si_sensitivity(spec.ai_channels[i].sensitivity_v_per_unit,
                                                          spec.ai_channels[i].unit or "m/s^2")
                                     for i in self.sensor_idx])
        self.ranges = np.array([c.range_v for c in spec.ai_channels])
        self.rng = np.random.default_rng([spec.seed, 7919])
        self.fifo: deque[np.ndarray] = deque()
        self._warmed: set[int] = set()  # block sizes the plant has been warmed for (push)
        self.fifo_samples = 0
        self.consumed = 0
        self.cond = threading.Condition()
        self.running = False
        self.t0 = 0.0
        self.faults = FaultInjector(parse_faults(spec.options.get("faults"), [c.name for c in spec.ai_channels],
                                                 ao_names),
                                    self.fs, [c.name for c in spec.ai_channels], self.ranges,
                                    self.noise_v_rms, spec.seed, ao_names)
        self.lost = False  # device-lost fault struck: every call fails from now on
        self.held_after_loss_v: np.ndarray | None = None  # what the D/A holds after the loss
        self.last_played_v = np.zeros(len(spec.ao_channels))
        self._rearm = False
        self.played_tail: deque[np.ndarray] = deque(maxlen=64)  # the last played blocks (a scope on the D/A)
        self.amplifier_enabled = False
        self.amplifier_disabled_at: int | None = None  # consumed-sample count when the amplifier went off

    def set_amplifier(self, enabled: bool) -> None:
        """The amplifier's enable line (works even when the card is lost: a separate relay)."""
        if self.amplifier_enabled and not enabled:
            self.amplifier_disabled_at = self.consumed
        self.amplifier_enabled = bool(enabled)

    def _make_plant(self, locations: list[str]):
        if self.fidelity == "model":
            for key in ("unit", "perturb", "hardware"):
                if key in self.spec.options:
                    raise ValueError(f"{key} needs fidelity = \"independent\" (the overlay model has no unit)")
            A, B, C, D = model_state_space(self.model, locations, self.newton_per_volt)
            return ZohPlant(A, B, C, D, 1.0 / self.fs)
        from sim_backend.independent_twin import RigHardware, assemble
        from sim_backend.twin_plant import TwinPlant

        truth = with_perturbation(draw(parse_unit(self.spec.options.get("unit", "nominal"))),
                                  self.spec.options.get("perturb"))
        hardware = RigHardware.from_options(self.spec.options.get("hardware"))
        options = getattr(self.spec.model, "options", self.spec.model)
        rod = bool(getattr(options, "traction_rod", True))
        ss = assemble(truth, hardware, locations, self.spec.amplifier_gain_a_per_v,
                      self.spec.shaker_force_constant_n_per_a, traction_rod=rod)
        return TwinPlant(ss, 1.0 / self.fs)

    # -- output side ----------------------------------------------------------------------
    def push(self, volts: np.ndarray, timeout_s: float = 10.0) -> None:
        volts = np.asarray(volts, dtype=float)
        stall = self.faults.write_stall_s(self.consumed) if self.faults.faults else 0.0
        if stall > 0:
            time.sleep(stall)
        with self.cond:
            deadline = time.monotonic() + timeout_s
            while not self.lost:
                queued = self._unplayed()
                if queued == 0 or queued + len(volts) <= self.capacity:
                    break
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise DaqTimeoutError("simulated rig: output buffer full (input not being read)")
                # real time: the D/A frees room by the wall clock; else only a read does
                self.cond.wait(min(remaining, (queued + len(volts) - self.capacity) / self.fs + 0.001)
                               if self._plays_by_clock() else remaining)
            if self.lost:
                raise DeviceLostError("simulated rig: device lost (USB disconnected)")
            self._check_dry()
            if len(volts) not in self._warmed:  # the twin's piece matrices for this block size, once
                self._warmed.add(len(volts))
                if hasattr(self.plant, "warm"):
                    self.plant.warm(len(volts))
            self.fifo.append(volts.copy())
            self.fifo_samples += len(volts)
            self.cond.notify_all()

    def _plays_by_clock(self) -> bool:
        return bool(self.spec.realtime and self.running and not self._rearm)

    def _unplayed(self) -> int:
        """Samples written and not yet played: in real time the D/A plays by the wall clock whether or
        not the input has read them back; on the virtual clock a sample plays when it is read."""
        if not self._plays_by_clock():
            return self.fifo_samples
        due = int((time.monotonic() - self.t0) * self.fs)
        return max(0, self.consumed + self.fifo_samples - max(due, self.consumed))

    def _check_dry(self) -> None:
        """Real time: the D/A plays by the wall clock; if it has run past everything written, the
        buffer ran dry (an underrun, reported by the next write). The stream then stops and
        restarts with the following write (its clock re-armed at that moment)."""
        if not (self.spec.realtime and self.running):
            return
        available = self.consumed + self.fifo_samples
        if self._rearm:  # the stream stopped on the underrun and restarts with this write
            self._rearm = False
            self.t0 = time.monotonic() - available / self.fs
            return
        due = (time.monotonic() - self.t0) * self.fs
        if due > available + 1:
            self._rearm = True
            raise OutputUnderrunError(f"simulated rig: output buffer ran dry at sample {available} "
                                      f"({(due - available) / self.fs:.3f} s late)")

    def _pop(self, n: int) -> np.ndarray:
        parts, need = [], n
        while need:
            head = self.fifo[0]
            if len(head) <= need:
                parts.append(self.fifo.popleft())
                need -= len(head)
            else:
                parts.append(head[:need])
                self.fifo[0] = head[need:]
                need = 0
        self.fifo_samples -= n
        return np.concatenate(parts)

    # -- input side ------------------------------------------------------------------------
    def acquire(self, n: int, timeout_s: float) -> np.ndarray:
        if self.spec.realtime:
            due = self.t0 + (self.consumed + n) / self.fs
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        with self.cond:
            fault = self.faults.stream_error(self.consumed) if self.faults.faults else None
            if fault == "device-lost":
                if not self.lost:
                    self.lost, self.held_after_loss_v = True, self.last_played_v.copy()
                    self.cond.notify_all()
                raise DeviceLostError(f"simulated rig: device lost (USB disconnected) at sample {self.consumed}")
            if fault == "underrun":
                raise OutputUnderrunError(f"simulated rig: output buffer ran dry at sample {self.consumed}")
            if self.spec.realtime:
                if self.fifo_samples < n:
                    raise OutputUnderrunError(f"simulated rig: output buffer ran dry at sample {self.consumed}")
            else:
                deadline = time.monotonic() + timeout_s
                while self.fifo_samples < n:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        raise DaqTimeoutError(f"simulated rig: no drive samples to play after {timeout_s} s")
                    self.cond.wait(remaining)
            volts_out = self._pop(n)
            start = self.consumed
            self.consumed += n
            self.last_played_v = volts_out[-1].copy()
            self.played_tail.append(volts_out)
            self.cond.notify_all()
        volts_in = self._respond(volts_out, start, self.faults.drive_gains(start, len(self.spec.ao_channels))
                                 if self.faults.faults else None)
        if fault == "overrun":
            raise InputOverrunError(f"simulated rig: input samples {start}..{start + n - 1} lost (buffer overwritten)")
        return volts_in

    def _respond(self, volts_out: np.ndarray, start: int = 0, drive_gains: np.ndarray | None = None) -> np.ndarray:
        """``drive_gains`` (n_ao,): what reaches each shaker per commanded volt (faults), None = 1."""
        n = len(volts_out)
        out = np.empty((n, len(self.spec.ai_channels)))
        if self.sensor_idx:
            response = self.plant.step_block(volts_out if drive_gains is None else volts_out * drive_gains)
            out[:, self.sensor_idx] = response * self.sensitivity
        for ai, ao in self.loop_idx:
            out[:, ai] = volts_out[:, ao]
        out += self.noise_v_rms * self.rng.standard_normal(out.shape)
        if self.resolution_bits:
            lsb = self.ranges / 2 ** (self.resolution_bits - 1)
            out = np.round(out / lsb) * lsb
        out = np.clip(out, -self.ranges, self.ranges)
        return self.faults.apply_sensor(start, out) if self.faults.faults else out


class SimAnalogOutput(AnalogOutput):
    def __init__(self, rig: SimRig):
        self.rig = rig
        self.started = False

    def configure(self, sample_rate_hz, channels) -> None:
        if abs(sample_rate_hz - self.rig.fs) > 1e-9:
            raise ValueError("simulated rig: output rate must equal the input rate (shared sample clock)")

    def start(self) -> None:
        self.started = True

    def write(self, volts: np.ndarray) -> None:
        volts = np.asarray(volts, dtype=float)
        if volts.ndim != 2 or volts.shape[1] != len(self.rig.spec.ao_channels):
            raise ValueError(f"simulated rig: write wants (n, {len(self.rig.spec.ao_channels)}) volts")
        self.rig.push(volts)

    def stop(self) -> None:
        self.started = False
        with self.rig.cond:
            self.rig.fifo.clear()
            self.rig.fifo_samples = 0
            self.rig.cond.notify_all()

    def close(self) -> None:
        self.stop()

    def capabilities(self) -> Capabilities:
        return Capabilities("simulated rig AO", tuple(c.name for c in self.rig.spec.ao_channels), (10.24,), True,
                            None, "exact ZOH twin; buffer %d samples" % self.rig.capacity)


class SimAnalogInput(AnalogInput):
    def __init__(self, rig: SimRig):
        self.rig = rig

    def configure(self, sample_rate_hz, channels) -> None:
        if abs(sample_rate_hz - self.rig.fs) > 1e-9:
            raise ValueError("simulated rig: configure with the rig's sample rate")

    def start(self) -> None:
        self.rig.running = True
        self.rig.t0 = time.monotonic()

    def read(self, n_samples: int, timeout_s: float = 10.0) -> np.ndarray:
        return self.rig.acquire(int(n_samples), timeout_s)

    def stop(self) -> None:
        self.rig.running = False

    def close(self) -> None:
        self.stop()

    def capabilities(self) -> Capabilities:
        return Capabilities("simulated rig AI", tuple(c.name for c in self.rig.spec.ai_channels), AI_RANGES_V, True,
                            None, f"noise {self.rig.noise_v_rms:g} V rms, {self.rig.resolution_bits}-bit")


def create(spec: BackendSpec) -> Backend:
    rig = SimRig(spec)
    return Backend("sim", SimAnalogOutput(rig), SimAnalogInput(rig),
                   ManualAmplifier(spec.amplifier_gain_a_per_v, set_enable_line=rig.set_amplifier),
                   description="simulated 1:24.5 rig (digital twin)" + (", real-time" if spec.realtime else ""),
                   extras={"rig": rig, "recorder_io_hook": rig.faults.disk_hook(), "realtime": spec.realtime})
