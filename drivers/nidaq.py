"""The NI part of the bench: twelve analog inputs and two analog outputs through ``nidaqmx``.

- Inputs: one task with the accelerometer channels of the rig file (``daq_channel``), the rig
  file's terminal configuration (differential on the thesis rig) and +-``ai_range_v``, timed by
  the device's sample clock at the loop rate in ``AcquisitionType.HW_TIMED_SINGLE_POINT`` mode,
  read with ``AnalogMultiChannelReader.read_one_sample`` into a preallocated array (array-shape
  verification off: no attribute queries per tick).
- Outputs: one on-demand task with the two torque channels at +-``ao_range_v``, written with
  ``AnalogMultiChannelWriter.write_one_sample`` (auto-start) right after each tick's compute.
- Watchdog: a ``WatchdogTask`` whose expiration state is 0 V on both outputs, reset every
  write, so the drives get 0 V if this process dies; a device without one (the 6031E has none)
  gets a warning and the run goes on without.
- Stopping (``safe``/``close``) writes 0 V first, always, then stops and clears the tasks.

Lateness: the Python API does not expose ``DAQmxWaitForNextSampleClock``. In HW-timed single
point mode the read itself waits for the next sample clock, so :class:`DaqSampleClock` is the
tick source, and a read that could not complete before the following sample clock surfaces as
``DaqWarning`` 209800 (and missed clocks as 209801/209802): while the tasks are open a warnings
filter turns ``DaqWarning`` into an exception (set once, no per-tick cost when on time), which
the read catches and counts as a late tick; the data of a late read is still complete.
Lateness in us is estimated from the host clock: wake time minus the earliest wake seen for
that tick of the grid.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile

LATE_WARNINGS = (209800, 209801, 209802)
_TERMINALS = {
    "differential": "DIFF",
    "rse": "RSE",
    "nrse": "NRSE",
    "pseudodifferential": "PSEUDO_DIFF",
}


class NiDaqIO:
    def __init__(self, spec: RigFile) -> None:
        import nidaqmx  # imported here: the simulated rigs never need the NI package

        self.nidaqmx = nidaqmx
        self.spec = spec
        self.daq = spec.daq
        self.period = spec.loop.period_s
        self.ai_names = [c.daq_channel for c in spec.accelerometers.channels]
        self.ao_names = [
            f"{self.daq.device}/{c}" if "/" not in c else c for c in self.daq.ao_channels
        ]
        self.accel_v = np.zeros(len(self.ai_names))
        self._out = np.zeros(2)
        self.ai = self.ao = self.watchdog = None
        self.reader = self.writer = None
        self.late_reads = 0
        self.warnings: list[str] = []

    def open(self) -> None:
        """Create and configure the tasks, write 0 V, start the input clock."""
        from nidaqmx.constants import AcquisitionType, TerminalConfiguration, VoltageUnits
        from nidaqmx.stream_readers import AnalogMultiChannelReader
        from nidaqmx.stream_writers import AnalogMultiChannelWriter

        from nidaqmx.errors import DaqWarning

        self._DaqWarning = DaqWarning
        self._warnings = warnings.catch_warnings()  # held from open to close
        self._warnings.__enter__()
        warnings.filterwarnings("error", category=DaqWarning)  # late reads become exceptions
        d = self.daq
        term = getattr(TerminalConfiguration, _TERMINALS[d.ai_terminal])
        self.ai = self.nidaqmx.Task("hil-ai")
        for name in self.ai_names:
            self.ai.ai_channels.add_ai_voltage_chan(
                name,
                terminal_config=term,
                min_val=-d.ai_range_v,
                max_val=d.ai_range_v,
                units=VoltageUnits.VOLTS,
            )
        self.ai.timing.cfg_samp_clk_timing(
            self.spec.loop.rate_hz, sample_mode=AcquisitionType.HW_TIMED_SINGLE_POINT
        )
        self.ao = self.nidaqmx.Task("hil-ao")
        for name in self.ao_names:
            self.ao.ao_channels.add_ao_voltage_chan(
                name, min_val=-d.ao_range_v, max_val=d.ao_range_v, units=VoltageUnits.VOLTS
            )
        self.reader = AnalogMultiChannelReader(self.ai.in_stream)
        self.reader.verify_array_shape = False
        self.writer = AnalogMultiChannelWriter(self.ao.out_stream, auto_start=True)
        self.writer.verify_array_shape = False
        self.write(0.0, 0.0)
        self._open_watchdog()
        self.ai.start()

    def _open_watchdog(self) -> None:
        if self.daq.watchdog_s <= 0:
            return
        from nidaqmx.constants import WatchdogAOExpirState
        from nidaqmx.errors import DaqError
        from nidaqmx.system import WatchdogTask
        from nidaqmx.system.watchdog import AOExpirationState

        try:
            wd = WatchdogTask(self.daq.device, "hil-watchdog", timeout=self.daq.watchdog_s)
            wd.cfg_watchdog_ao_expir_states(
                [
                    AOExpirationState(
                        physical_channel=name,
                        expiration_state=0.0,
                        output_type=WatchdogAOExpirState.VOLTAGE,
                    )
                    for name in self.ao_names
                ]
            )
            wd.start()
            self.watchdog = wd
        except DaqError as exc:
            self.warnings.append(
                f"no hardware watchdog on {self.daq.device} ({exc}); a crash "
                "leaves the last command on the drives"
            )

    def read(self) -> bool:
        """Wait for the next sample clock and read the 12 voltages; True if the read was late."""
        try:
            self.reader.read_one_sample(self.accel_v, timeout=self.daq.read_timeout_s)
        except self._DaqWarning as w:  # raised, not printed, while the tasks are open
            if getattr(w, "error_code", None) in LATE_WARNINGS:
                self.late_reads += 1
                return True
            raise
        return False

    def write(self, az_volts: float, el_volts: float) -> None:
        out = self._out
        out[0] = az_volts
        out[1] = el_volts
        self.writer.write_one_sample(out, timeout=self.daq.read_timeout_s)
        if self.watchdog is not None:
            self.watchdog.reset_timer()

    def close(self) -> None:
        """0 V first, then stop and clear everything (idempotent)."""
        errors = []
        if self.writer is not None:
            try:
                self.write(0.0, 0.0)
            except Exception as exc:  # noqa: BLE001 - still stop and clear the tasks
                errors.append(exc)
        for task in (self.ai, self.ao, self.watchdog):
            if task is None:
                continue
            try:
                task.stop()
            except Exception as exc:  # noqa: BLE001
                errors.append(exc)
            try:
                task.close()
            except Exception as exc:  # noqa: BLE001
                errors.append(exc)
        self.ai = self.ao = self.watchdog = self.writer = self.reader = None
        if getattr(self, "_warnings", None) is not None:
            self._warnings.__exit__(None, None, None)  # the filters as they were before open
            self._warnings = None
        if errors:
            raise errors[0]


class DaqSampleClock:
    """The tick source of the bench: the NI input's sample clock (HW-timed single point).

    ``wait()`` is the blocking read of the next sample; the voltages are then in ``io.accel_v``.
    Tick indices and lateness come from the host clock against the sample grid: the grid's
    origin is the earliest (wake - k * period) seen, so a late wake shows as lateness and a
    missed sample clock as a skipped tick.
    """

    realtime = True  # the DAQ's sample clock: every tick has a deadline

    def __init__(self, io: NiDaqIO) -> None:
        self.io = io
        self.period = io.period
        self.pre_deadline = None  # blocks in the DAQ read: no spin window to run it in
        self._period_ns = int(round(io.period * 1e9))
        self.lateness_ns = 0
        self.wake_ns = 0
        self.skipped = 0
        self.late_reads = 0
        self._origin = None
        self.tick = -1

    def start(self) -> None:
        self._origin = None
        self.tick = -1

    def wait(self) -> int:
        late = self.io.read()
        now = time.perf_counter_ns()
        if self._origin is None:
            self._origin = now
            self.tick = 0
        else:
            k = max(self.tick + 1, int(round((now - self._origin) / self._period_ns)))
            self.skipped += k - self.tick - 1
            self.tick = k
            self._origin = min(self._origin, now - k * self._period_ns)
        self.wake_ns = now
        self.lateness_ns = now - (self._origin + self.tick * self._period_ns)
        if late:
            self.late_reads += 1
        return self.tick
