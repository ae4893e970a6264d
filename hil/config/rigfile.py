"""Rig files (``profiles/rigs/*.toml``): the validated description of one rig.

Units in the file are those an engineer reads off a data sheet or the thesis (deg/s, (deg/s)^2,
V, counts); :mod:`hil.units` converts them where they are used. Every field is checked on load,
unknown keys are refused, and a bad file is a :class:`hil.config.validation.ConfigError`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    AfterValidator,
    ConfigDict,
    Field,
    SerializeAsAny,
    field_validator,
    model_validator,
)

from hil.config.channels import N_ACCEL_CHANNELS, N_GYROS
from hil.config.controllers import ControllerTables, tables_model
from hil.config.model import StrictModel
from hil.config.rig_kinds import RIG_KINDS, rig_kind
from hil.config.validation import read_text_file, read_toml, validate

BodyAxis = Literal["x", "y", "z"]


class RealtimeSpec(StrictModel):
    """How the wall-clock loop asks the OS for real time (each falls back with a warning)."""

    fifo_priority: Annotated[
        int, Field(ge=0, le=99, description="SCHED_FIFO priority, 0 = off")
    ] = 50
    cpu: Annotated[int, Field(ge=-1, le=1023, description="CPU to pin to, -1 = the last one")] = -1
    lock_memory: bool = True  # mlockall(MCL_CURRENT | MCL_FUTURE)
    freeze_gc: bool = True  # gc.collect(); gc.freeze(); gc.disable() for the run
    spin_us: Annotated[
        float, Field(ge=0, le=5000, description="busy-wait before each deadline")
    ] = 200.0
    warm_before_deadline: bool = True
    """At the start of each spin window run the tick's code once on shadow copies (the loop and
    the safety checks on the last sample), so that the tick itself finds its code and data in
    the cache after the idle gap (docs/wall-clock-tick.md); it costs 38-50 us median of the spin
    window (tools/bench_warm_pass.py)."""


class LoopSpec(StrictModel):
    rate_hz: Annotated[float, Field(gt=0, le=10000, description="control loop rate, Hz")] = 1000.0
    # ticks in a row whose command came late (the drive holds the last one meanwhile)
    max_consecutive_overruns: Annotated[int, Field(ge=1, le=100000)] = 20
    realtime: RealtimeSpec = RealtimeSpec()

    @property
    def period_s(self) -> float:
        """The tick's period, s: the one place it is worked out (everything else reads it)."""
        return 1.0 / self.rate_hz

    def substep_s(self, substeps: int) -> float:
        """The plant's integration step, s, at ``substeps`` per tick."""
        return 1.0 / (self.rate_hz * substeps)


class TelemetrySpec(StrictModel):
    """Live telemetry over Zenoh (README: key space and payload). Loopback only unless
    ``config_file`` (a Zenoh JSON5 config) says otherwise."""

    enabled: bool = False
    rig_id: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_\-]+$")] = "gimbal"
    listen: Annotated[
        str, Field(pattern=r"^tcp/127\.0\.0\.1:\d+$", description="loopback endpoint")
    ] = "tcp/127.0.0.1:7447"
    rate_hz: Annotated[float, Field(gt=0, le=1000)] = 100.0
    linger_s: Annotated[
        float,
        Field(ge=0, le=600, description="after the run: its final status stays queryable"),
    ] = 2.0
    batch: Annotated[
        int, Field(ge=1, le=40, description="samples per message (payload < 3 KB)")
    ] = 10
    config_file: str | None = None
    # accept `abort` on hil/<rig_id>/command/abort: only with a config file that authenticates
    # (user/password or TLS) and restricts the key by access control (profiles/zenoh/)
    abort: bool = False

    @model_validator(mode="after")
    def _abort_needs_security(self) -> TelemetrySpec:
        if self.abort and not self.config_file:
            raise ValueError(
                "abort = true needs config_file: a Zenoh config with authentication "
                "and access control (see profiles/zenoh/rig-secure.json5)"
            )
        return self


class IdentificationSafety(StrictModel):
    """Looser limits for ``hil identify`` (open-loop sweeps and constant-rate motion), each
    replacing the run's limit of the same name when set."""

    max_rate_dps: Annotated[float, Field(gt=0, le=10000)] | None = None
    max_angle_deg: (
        tuple[Annotated[float, Field(gt=0, le=100000)], Annotated[float, Field(gt=0, le=100000)]]
        | None
    ) = None
    max_torque_at_limit_s: Annotated[float, Field(gt=0, le=3600)] | None = None


class SafetySpec(StrictModel):
    """Limits that send the loop to the safe state (outputs to zero within the tick). Each
    field's docstring is its description in error messages."""

    model_config = ConfigDict(use_attribute_docstrings=True)

    max_stale_ticks: Annotated[int, Field(ge=1, le=100000)] = 5
    """ticks without a fresh gyro/encoder frame"""
    max_frame_errors: Annotated[int, Field(ge=1, le=100000)] = 100
    """ticks that lost a frame to a CRC error, within frame_error_window_ticks"""
    frame_error_window_ticks: Annotated[int, Field(ge=1, le=1000000)] = 1000
    max_rate_dps: Annotated[float, Field(gt=0, le=10000)] = 200.0
    """relative (gimbal to base) rate per axis, from the encoders"""
    max_angle_deg: tuple[
        Annotated[float, Field(gt=0, le=100000)], Annotated[float, Field(gt=0, le=100000)]
    ] = (360.0, 60.0)
    """|relative angle| per axis (az, el)"""
    max_torque_at_limit_s: Annotated[float, Field(gt=0, le=3600)] = 0.5
    """time a torque command may stay at its limit"""
    max_stall_ms: Annotated[float, Field(gt=0, le=10000)] = 20.0
    """wall clock: longest one tick may be late, skipped or computing"""
    identification: IdentificationSafety = IdentificationSafety()

    def for_identification(self) -> SafetySpec:
        """These limits with the ``[safety.identification]`` overrides (``hil identify``)."""
        return self.model_copy(update=self.identification.model_dump(exclude_none=True))


class AxisSpec(StrictModel):
    """One gimbal axis (thesis 3.1): rigid inertia, bearing friction, drive, encoder."""

    inertia_kgm2: Annotated[float, Field(gt=0, le=100)]
    coulomb_friction_nm: Annotated[float, Field(ge=0, le=100)]
    stiction_nm: Annotated[float, Field(ge=0, le=100, description="break-away torque >= Coulomb")]
    viscous_friction_nms_per_rad: Annotated[float, Field(ge=0, le=1000)] = 0.0
    drive_gain_nm_per_v: Annotated[float, Field(gt=0, le=1000)]
    output_limit_v: Annotated[float, Field(gt=0, le=10)]
    encoder_counts_per_rev: Annotated[int, Field(gt=0, le=2**40)]

    @model_validator(mode="after")
    def _stiction_not_below_coulomb(self) -> AxisSpec:
        if self.stiction_nm < self.coulomb_friction_nm:
            raise ValueError(
                f"stiction_nm = {self.stiction_nm} is below coulomb_friction_nm = "
                f"{self.coulomb_friction_nm} (allowed: stiction_nm >= coulomb_friction_nm)"
            )
        return self


class AxesSpec(StrictModel):
    az: AxisSpec
    el: AxisSpec


class AccelSensorSpec(StrictModel):
    """One triaxial accelerometer: position in elevation-body axes, and its axes' orientation."""

    name: Annotated[str, Field(min_length=1)]
    position_m: Annotated[list[float], Field(min_length=3, max_length=3)]
    # rows: the sensor's own x, y, z axes expressed in body axes (identity when aligned)
    orientation: Annotated[
        list[Annotated[list[float], Field(min_length=3, max_length=3)]],
        Field(min_length=3, max_length=3),
    ] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]

    @model_validator(mode="after")
    def _orthonormal(self) -> AccelSensorSpec:
        m = self.orientation
        for i in range(3):
            for j in range(3):
                dot = sum(m[i][k] * m[j][k] for k in range(3))
                if abs(dot - (1.0 if i == j else 0.0)) > 1e-6:
                    raise ValueError(
                        f"orientation of sensor {self.name!r} is not orthonormal "
                        "(allowed: a rotation matrix, rows = sensor axes in body axes)"
                    )
        return self

    def direction(self, axis: str) -> tuple[float, float, float]:
        """The body-axes unit vector a channel of this sensor measures along."""
        x, y, z = self.orientation["xyz".index(axis)]
        return (x, y, z)


class AccelChannelSpec(StrictModel):
    sensor: Annotated[str, Field(min_length=1)]
    axis: BodyAxis
    scale_v_per_mps2: Annotated[float, Field(gt=0, le=10)]
    bias_v: Annotated[float, Field(ge=-10, le=10)] = 0.0
    daq_channel: str | None = None


class AccelerometersSpec(StrictModel):
    """The triaxial accelerometer array on the elevation body (thesis 2.1.3, 4.1.6)."""

    range_g: Annotated[float, Field(gt=0, le=1000)]
    # a channel at or beyond this fraction of its range counts as saturated (5.2)
    saturation_fraction: Annotated[float, Field(gt=0, le=1)] = 0.98
    sensors: Annotated[list[AccelSensorSpec], Field(min_length=4, max_length=4)]
    channels: Annotated[
        list[AccelChannelSpec],
        Field(min_length=N_ACCEL_CHANNELS, max_length=N_ACCEL_CHANNELS),
    ]

    @model_validator(mode="after")
    def _geometry(self) -> AccelerometersSpec:
        names = [s.name for s in self.sensors]
        if len(set(names)) != len(names):
            raise ValueError(f"sensor names must be unique, got {names}")
        pairs = [(c.sensor, c.axis) for c in self.channels]
        for c in self.channels:
            if c.sensor not in names:
                raise ValueError(f"channel names unknown sensor {c.sensor!r} (allowed: {names})")
        if len(set(pairs)) != len(pairs):
            raise ValueError("each (sensor, axis) pair may appear in one channel only")
        from hil.config.array_geometry import ArrayGeometryError, channel_lines, checked_design

        try:
            checked_design(*channel_lines(self))
        except ArrayGeometryError as exc:
            raise ValueError(str(exc)) from None
        return self


def thesis_placement(spec: AccelerometersSpec) -> tuple[float, dict[tuple[str, BodyAxis], int]]:
    """Arm length r and channel index map of the thesis placement (eqs. 2.44-2.46).

    One sensor at the origin O, one at r along each body axis, all aligned with the body; the
    outer sensors must measure the two axes perpendicular to their arm. Returns r and
    {(role, axis): channel index} with roles 'O', 'x', 'y', 'z' (P1, P2, P3 of the thesis);
    raises ValueError saying what does not match.
    """
    identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    for s in spec.sensors:
        if any(
            abs(s.orientation[i][j] - identity[i][j]) > 1e-12 for i in range(3) for j in range(3)
        ):
            raise ValueError(f"sensor {s.name!r} is not aligned with the body axes")
    roles: dict[str, str] = {}
    arm = None
    for s in spec.sensors:
        p = s.position_m
        nonzero = [i for i, v in enumerate(p) if abs(v) > 1e-12]
        if not nonzero:
            roles[s.name] = "O"
            continue
        if len(nonzero) != 1 or p[nonzero[0]] <= 0:
            raise ValueError(
                f"sensor {s.name!r} at {p}: the thesis placement needs the centre sensor at the "
                "origin and the others on the positive x, y and z axes"
            )
        r = p[nonzero[0]]
        if arm is not None and not math.isclose(r, arm, rel_tol=1e-9):
            raise ValueError(
                f"sensor {s.name!r}: arm {r} m differs from {arm} m (equal arms needed)"
            )
        arm = r
        roles[s.name] = "xyz"[nonzero[0]]
    if sorted(roles.values()) != ["O", "x", "y", "z"] or arm is None:
        raise ValueError(f"sensors must be one at O and one on each of x, y, z; got {roles}")
    index = {(roles[c.sensor], c.axis): i for i, c in enumerate(spec.channels)}
    needed = [
        ("O", "x"),
        ("O", "y"),
        ("O", "z"),
        ("x", "y"),
        ("x", "z"),
        ("y", "x"),
        ("y", "z"),
        ("z", "x"),
        ("z", "y"),
    ]
    missing = [f"{role}.{axis}" for role, axis in needed if (role, axis) not in index]
    if missing:
        raise ValueError(f"channels missing for eqs. 2.44-2.46: {', '.join(missing)}")
    return arm, index


class GyrosSpec(StrictModel):
    """Three single-axis rate gyros on the elevation body (thesis 4.1.5)."""

    range_dps: Annotated[float, Field(gt=0, le=10000)]
    axes: Annotated[list[BodyAxis], Field(min_length=N_GYROS, max_length=N_GYROS)]

    @model_validator(mode="after")
    def _all_axes(self) -> GyrosSpec:
        if sorted(self.axes) != ["x", "y", "z"]:
            raise ValueError(f"gyro axes must be x, y and z once each, got {self.axes}")
        return self


class EstimatorSpec(StrictModel):
    """Kalman filter of thesis 3.2.3 (``fused``) or 3.2.4 (``rate-only``), in degree units."""

    kind: Literal["fused", "rate-only"] = "fused"
    q_jerk_deg: Annotated[float, Field(gt=0, le=1e15, description="(deg/s^3)^2 per step")] = 1e9
    r_rate_dps2: Annotated[float, Field(gt=0, le=1e6, description="(deg/s)^2")] = 0.0054
    r_accel_dps2: Annotated[float, Field(gt=0, le=1e9, description="(deg/s^2)^2")] = 58.25
    rate_hz: (
        Annotated[
            float,
            Field(
                gt=0,
                le=100000,
                description="sensing and filter rate, Hz: loop.rate_hz times 1-10 (default: "
                "loop.rate_hz; the thesis's real-time model: 5000)",
            ),
        ]
        | None
    ) = None

    @property
    def rate_only(self) -> bool:
        """The gyro-only filter of 3.2.4 (no array acceleration in the measurement)."""
        return _RATE_ONLY[self.kind]


_RATE_ONLY = {"fused": False, "rate-only": True}  # EstimatorSpec.kind: measures the array?


class ZeroingSpec(StrictModel):
    """Offset removal at the start of each run by averaging at rest (3.2.2, 4.2)."""

    duration_s: Annotated[float, Field(ge=0, le=600, description="0 disables zeroing")] = 1.0
    accelerometers: bool = True
    gyros: bool = True
    max_rate_dps: Annotated[float, Field(gt=0, le=100, description="gyro RMS at rest")] = 0.5
    max_encoder_deg: Annotated[float, Field(gt=0, le=10, description="encoder span at rest")] = 0.01


Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Tensor3 = Annotated[list[Vector3], Field(min_length=3, max_length=3)]


def _check_tensor(name: str, t: list[list[float]]) -> None:
    """Symmetric and positive definite (Sylvester: the leading minors positive), in plain
    floats: a file check needs no numpy."""
    if any(abs(t[i][j] - t[j][i]) > 1e-12 for i in range(3) for j in range(i)):
        raise ValueError(f"{name} is not symmetric (allowed: a symmetric inertia tensor)")
    m1 = t[0][0]
    m2 = t[0][0] * t[1][1] - t[0][1] * t[1][0]
    m3 = (
        t[0][0] * (t[1][1] * t[2][2] - t[1][2] * t[2][1])
        - t[0][1] * (t[1][0] * t[2][2] - t[1][2] * t[2][0])
        + t[0][2] * (t[1][0] * t[2][1] - t[1][1] * t[2][0])
    )
    if not (m1 > 0 and m2 > 0 and m3 > 0):
        raise ValueError(f"{name} is not positive definite (allowed: positive principal inertias)")


class GimbalBodySpec(StrictModel):
    """One gimbal's mass properties, its compliance (3.3.6) and its motor's cogging (Fig 3.4)."""

    mass_kg: Annotated[float, Field(gt=0, le=1000)]
    cog_m: Vector3
    inertia_kgm2: Tensor3 = Field(description="about the COG, body axes")
    stiffness_nm_per_rad: Annotated[float, Field(ge=0, le=1e9, description="0 = rigid")] = 0.0
    damping_nms_per_rad: Annotated[float, Field(ge=0, le=1e6)] = 0.0
    cogging_nm: Annotated[float, Field(ge=0, le=100)] = 0.0
    cogging_cycles_per_rev: Annotated[int, Field(ge=0, le=10000)] = 0

    @model_validator(mode="after")
    def _tensor(self) -> GimbalBodySpec:
        _check_tensor("inertia_kgm2", self.inertia_kgm2)
        return self


class AzimuthBodySpec(GimbalBodySpec):
    """The outer (azimuth) gimbal: what the azimuth motor moves but the elevation motor does not
    (3.1.2.1), split into a motor side and the rest (which carries the sensors) by the compliance."""

    motor_side_fraction: Annotated[float, Field(gt=0, lt=1)] = 0.4


class ElevationBodySpec(GimbalBodySpec):
    """The inner (elevation) gimbal with the inertial sensors (3.1.2.2) and a compliant appendage."""

    appendage_fraction: Annotated[float, Field(gt=0, lt=1)] = 0.1


class PlantSpec(StrictModel):
    """Software-plant settings (simulated rigs only)."""

    coupled: bool = True
    substeps_per_tick: Annotated[int, Field(ge=1, le=200)] = 4
    gravity_mps2: Annotated[float, Field(ge=0, le=20)] = 9.80665
    initial_az_deg: Annotated[float, Field(ge=-180, le=180)] = 0.0
    initial_el_deg: Annotated[float, Field(ge=-90, le=90)] = 0.0
    azimuth: AzimuthBodySpec
    elevation: ElevationBodySpec
    drive_time_constant_s: Annotated[float, Field(ge=0, le=0.1)] = 1e-4
    dac_bits: Annotated[int, Field(ge=0, le=32, description="0 = no quantization")] = 16
    adc_bits: Annotated[int, Field(ge=0, le=32, description="0 = no quantization")] = 16
    adc_range_v: Annotated[float, Field(gt=0, le=10)] = 10.0
    gyro_noise_var_dps2: Annotated[float, Field(ge=0, le=100, description="(deg/s)^2")] = 0.0054
    gyro_bandwidth_hz: Annotated[float, Field(ge=0, le=10000, description="0 = none")] = 0.0
    accel_bandwidth_hz: Annotated[float, Field(ge=0, le=100000, description="0 = none")] = 0.0
    # target covariance of the array's angular acceleration; per-channel noise follows from the
    # array geometry and the ADC quantization
    array_noise_var_dps2: Annotated[float, Field(ge=0, le=1e6, description="(deg/s^2)^2")] = 58.25
    accel_offset_std_v: Annotated[float, Field(ge=0, le=1, description="true channel offsets")] = (
        0.0
    )
    gyro_delay_s: Annotated[float, Field(ge=0, le=0.05)] = 0.0015
    accel_delay_s: Annotated[float, Field(ge=0, le=0.05)] = 0.0015


class DaqSpec(StrictModel):
    """NI-DAQmx device of the bench (thesis 4.1.8: NI 6031E)."""

    device: Annotated[str, Field(min_length=1)]
    ai_terminal: Literal["differential", "rse", "nrse", "pseudodifferential"] = "differential"
    ai_range_v: Annotated[float, Field(gt=0, le=10)] = 10.0
    ao_channels: Annotated[list[str], Field(min_length=2, max_length=2)]
    ao_range_v: Annotated[float, Field(gt=0, le=10)] = 10.0
    # hardware watchdog: the outputs go to 0 V if the loop stops resetting it (0 = none; not
    # every device has one - the driver warns and goes on without)
    watchdog_s: Annotated[float, Field(ge=0, le=10)] = 0.05
    read_timeout_s: Annotated[
        float, Field(gt=0, le=10, description="longest wait for a sample clock")
    ] = 0.1


class FrameSpec(StrictModel):
    """The card's frame format (docs/serial-card-protocol.md); defaults are the documented one."""

    sync: Annotated[
        int, Field(ge=0, le=0xFFFF, description="sync word, sent in the byte order")
    ] = 0xA55A
    byte_order: Literal["little", "big"] = "little"
    gyro_lsb_dps: Annotated[
        float, Field(gt=0, le=1.0, description="deg/s per count of the int32 rates")
    ] = 1e-5
    crc_init: Annotated[int, Field(ge=0, le=0xFFFF)] = 0xFFFF  # CRC-16/CCITT (poly 0x1021)
    # repair a frame with one flipped bit from its CRC syndrome; a repaired frame must also be
    # plausible (within the gyro range, and within these steps of the last frame)
    correct_single_bit: bool = False
    # 5 deg/s per 1 ms frame = 5000 deg/s^2: above the azimuth's torque-limited 3150 deg/s^2
    # (2.2 N m / 0.04 kg m^2) plus a 10 Hz base motion's 200 deg/s^2
    max_gyro_step_dps: Annotated[
        float, Field(gt=0, le=10000, description="largest gyro rate change between frames")
    ] = 5.0
    max_encoder_step_deg: Annotated[
        float, Field(gt=0, le=360, description="largest encoder change between frames")
    ] = 1.0

    @model_validator(mode="after")
    def _silence_is_no_frame(self) -> FrameSpec:
        """A line stuck low (a break, a cut cable: 0x00 bytes) or high (0xFF) must never decode
        as frames: a sync word of 0x0000 or 0xFFFF would let it (with ``crc_init`` 0 the CRC of
        zeros is 0: 2 MB of zeros were 71,428 valid frames)."""
        if self.sync in (0x0000, 0xFFFF):
            raise ValueError(
                f"sync = {self.sync:#06x}: what a stuck line sends, so silence would decode as "
                "frames (allowed: 0x0001-0xfffe; the card's documented word is 0xa55a)"
            )
        return self


class SerialSpec(StrictModel):
    """Gyro/encoder serial interface card (thesis 4.1.7)."""

    port: Annotated[str, Field(min_length=1)]
    baudrate: Annotated[int, Field(gt=0, le=20_000_000)] = 921600
    frame: FrameSpec = FrameSpec()
    read_timeout_s: Annotated[
        float,
        Field(
            ge=0,
            le=1.0,
            description="0: never block the loop; the bench-sim rig in virtual time waits for each tick's frame",
        ),
    ] = 0.0


class AxisEnvelope(StrictModel):
    position: Annotated[
        list[float], Field(min_length=2, max_length=2, description="[min, max]; deg or m")
    ]
    velocity: Annotated[float, Field(gt=0, description="deg/s or m/s")]
    acceleration: Annotated[float, Field(gt=0, description="deg/s^2 or m/s^2")]


class PlatformSpec(StrictModel):
    """Motion-platform envelope (Table 4.1): rotations in degrees, translations in metres."""

    yaw: AxisEnvelope
    pitch: AxisEnvelope
    roll: AxisEnvelope
    surge: AxisEnvelope
    sway: AxisEnvelope
    heave: AxisEnvelope


def _registered_rig_kind(name: str) -> str:
    if name not in RIG_KINDS:
        raise ValueError(
            f"no rig kind {name!r} is installed (allowed: {', '.join(RIG_KINDS.names())})"
        )
    return name


class RigFile(StrictModel):
    """A rig of a registered kind (:mod:`hil.config.rig_kinds`): the shipped ``simulated`` (the
    software plant), ``bench`` (NI-DAQmx and the serial card) or ``bench-sim`` (the software
    plant for the NI part, the serial path real through pyserial and the card emulator on a
    pseudo-terminal)."""

    kind: Annotated[str, AfterValidator(_registered_rig_kind)]
    name: Annotated[str, Field(min_length=1)]
    loop: LoopSpec = LoopSpec()
    axes: AxesSpec
    accelerometers: AccelerometersSpec
    gyros: GyrosSpec
    estimator: EstimatorSpec = EstimatorSpec()
    zeroing: ZeroingSpec = ZeroingSpec()
    safety: SafetySpec = SafetySpec()
    telemetry: TelemetrySpec = TelemetrySpec()
    controllers: SerializeAsAny[ControllerTables]  # the registered controller kinds' tables
    plant: PlantSpec | None = None
    platform: PlatformSpec | None = None
    daq: DaqSpec | None = None
    serial: SerialSpec | None = None

    @field_validator("controllers", mode="wrap")
    @classmethod
    def _controller_tables(cls, value, handler):
        """Validated by the model of the registered kinds' tables (:func:`tables_model`)."""
        if isinstance(value, ControllerTables):
            return value
        return tables_model().model_validate(value)

    @model_validator(mode="after")
    def _sections_for_kind(self) -> RigFile:
        kind = rig_kind(self.kind)
        for section in kind.requires:
            if getattr(self, section) is None:
                raise ValueError(f"a {self.kind} rig needs a [{section}] table")
        for section in kind.refuses:
            if getattr(self, section) is not None:
                raise ValueError(f"a {self.kind} rig takes no [{section}] table")
        est_hz = self.estimator.rate_hz or self.loop.rate_hz
        ratio = est_hz / self.loop.rate_hz
        n_sub = int(round(ratio))
        if abs(ratio - n_sub) > 1e-9 or not 1 <= n_sub <= 10:
            raise ValueError(
                f"estimator.rate_hz = {self.estimator.rate_hz} is not loop.rate_hz "
                f"({self.loop.rate_hz}) times a whole number "
                f"(allowed: {self.loop.rate_hz} x 1..10)"
            )
        if n_sub > 1 and self.plant is not None and self.plant.substeps_per_tick % n_sub:
            raise ValueError(
                f"estimator.rate_hz = {self.estimator.rate_hz} samples the sensors "
                f"{n_sub} times a tick, which plant.substeps_per_tick = "
                f"{self.plant.substeps_per_tick} cannot place on its substeps "
                f"(allowed: substeps_per_tick a multiple of {n_sub})"
            )
        why = kind.check(self)  # the kind's own rules
        if why:
            raise ValueError(why)
        return self


def samples_per_tick(spec: RigFile) -> int:
    """How many sensor samples the filter takes per loop tick (estimator.rate_hz / loop.rate_hz)."""
    return int(round((spec.estimator.rate_hz or spec.loop.rate_hz) / spec.loop.rate_hz))


class LoadedRig:
    """A validated rig file together with where it came from and its exact text."""

    def __init__(self, path: Path, spec: RigFile, text: str) -> None:
        self.path = path
        self.spec = spec
        self.text = text


def load_rig(path: Path | str) -> LoadedRig:
    p = Path(path)
    text = read_text_file(p, what="rig file")
    spec = validate(RigFile, read_toml(p), p)
    return LoadedRig(p, spec, text)


def torque_limit(spec: RigFile, axis: str) -> float:
    """The axis's peak torque, N m: its output limit through the drive gain."""
    ax = getattr(spec.axes, axis)
    return ax.output_limit_v * ax.drive_gain_nm_per_v
