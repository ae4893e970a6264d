"""``hil replay``: a recorded run back to the console, or through the loop again offline.

- Republish: the log's ticks go out as live telemetry (``hil/<rig>/telemetry/loop``, the same
  payload as a live run, status state ``replay``) at ``speed`` times real time, so ``hil
  monitor`` can review a run.
- Offline (software-in-the-loop): the recorded *raw* signals (accelerometer volts, gyro rates,
  encoder counts, status) go through a fresh :class:`~hil.loop.fused_loop.FusedLoop` built from the
  run's own rig file (its metadata) with the run's zero offsets, and a controller of your
  choice, into a new MCAP log. Same controller: the replay reproduces the recorded loop exactly
  (tested). Another one: its commands on identical data (torque rms and its difference from
  the recorded one) - open loop, since the recorded plant answered the original commands, so
  the figure of merit (the integral of the fused rate) compares estimators, not controllers.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
from pathlib import Path

import numpy as np

from hil.record import layout as R
from hil.loop.fused_loop import FusedLoop
from hil.record.mcap_write import McapRunLog
from hil.record.mcap_read import read_run
from hil.record.metrics import StabilizationMetric
from hil.config.controllers import CONTROLLERS
from hil.rig.interface import RawSample, Status
from hil.config.rigfile import RigFile, samples_per_tick
from hil.config.validation import ConfigError, validate


def rows_of(ticks: np.ndarray) -> np.ndarray:
    """The log's structured ticks as record rows (n x N_FIELDS float64; truth NaN if absent)."""
    out = np.full((len(ticks), R.N_FIELDS), np.nan)
    for name in R.FIELDS:
        base = name.split("[")[0]
        if base not in (ticks.dtype.names or ()):
            continue
        col = ticks[base]
        if col.ndim == 2:
            i = int(name[name.index("[") + 1 : -1])
            out[:, R.INDEX[name]] = col[:, i]
        else:
            out[:, R.INDEX[name]] = col
    return out


RUN_KEYS = ("rig_toml", "controller", "axis", "settle_s", "profile")


def load_logged_run(path: Path | str) -> tuple[np.ndarray, dict, RigFile]:
    """(ticks, metadata, rig spec) of a run log; ConfigError naming the file and what is
    missing or damaged (no tick, no run metadata, a rig file that does not validate, raw
    signals that are not finite)."""
    topics, meta = read_run(path)
    run = meta.get("run", {})
    missing = [k for k in RUN_KEYS if k not in run]
    if missing:
        raise ConfigError(
            path, [f"metadata `run`: missing {', '.join(missing)} (not a hil run log)"]
        )
    where = f"{path} (metadata run.rig_toml)"
    try:
        data = tomllib.loads(run["rig_toml"])
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise ConfigError(where, [f"not valid TOML: {exc}"]) from None
    spec = validate(RigFile, data, where)
    if run["axis"] not in ("az", "el") or run["controller"] not in CONTROLLERS:
        raise ConfigError(
            path,
            [f"metadata `run`: axis {run['axis']!r} / controller {run['controller']!r} unknown"],
        )
    try:
        settle = float(run["settle_s"])
    except ValueError:
        settle = math.nan
    if not 0 <= settle < 1e6:
        raise ConfigError(
            path, [f"metadata `run.settle_s` = {run['settle_s']!r}: allowed a number >= 0"]
        )
    ticks = topics.get(R.TICK_TOPIC)
    if ticks is None or len(ticks) == 0:
        raise ConfigError(path, [f"no {R.TICK_TOPIC} message: nothing to replay"])
    raw = [ticks[f] for f in ("t", "accel_v", "gyro_dps", "encoder_counts")]
    for name, col in zip(("t", "accel_v", "gyro_dps", "encoder_counts"), raw):
        bad = (
            ~np.isfinite(col.astype(float))
            if col.ndim == 1
            else ~np.isfinite(col.astype(float)).all(axis=1)
        )
        if bad.any():
            raise ConfigError(
                path,
                [
                    f"tick {int(np.argmax(bad))}: {name} is not finite (a "
                    "damaged log; allowed: finite raw signals)"
                ],
            )
    if len(ticks) > 1 and not (np.diff(ticks["t"]) >= 0).all():
        raise ConfigError(path, ["tick times go backwards (a damaged log)"])
    return ticks, meta, spec


def replay_offline(path: Path | str, out: Path | str, controller: str | None = None) -> dict:
    """Run the loop again on the log's raw signals; returns the figures of both."""
    ticks, meta, spec = load_logged_run(path)
    if samples_per_tick(spec) > 1:
        raise ConfigError(
            Path(path),
            [
                f"estimator.rate_hz = {spec.estimator.rate_hz:g}: the log holds one inertial "
                "sample per tick, not the filter's earlier samples, so the run cannot be replayed "
                f"(allowed: a run logged with estimator.rate_hz = loop.rate_hz = "
                f"{spec.loop.rate_hz:g})"
            ],
        )
    run = meta["run"]
    controller = controller or run["controller"]
    loop = _zeroed_loop(spec, controller, meta.get("zeroing", {}))
    axis, settle = run["axis"], float(run["settle_s"])
    metric = StabilizationMetric(axis, settle)
    log = McapRunLog(
        out,
        dict(run) | {"replay_of": str(path), "controller": controller, "replay": "offline"},
        with_truth=False,
    )
    stream = R.RecordStream([log, metric])
    sample = RawSample()
    row = np.full(R.N_FIELDS, np.nan)
    src = rows_of(ticks)
    src = src[(src[:, R.STATUS].astype(np.int64) & int(Status.SAFE_STATE)) == 0]  # read samples
    ti, ai, gi, ei, si = R.T, R.ACCEL_V, R.GYRO_DPS, R.ENCODER, R.STATUS
    tq = R.INDEX[f"{axis}_torque"]
    rate_col, acc_col = R.INDEX[f"{axis}_rate_fused"], R.INDEX[f"{axis}_accel_fused"]
    torque = np.zeros(len(src))
    rate = np.zeros(len(src))
    acc = np.zeros(len(src))
    try:
        for k in range(len(src)):
            r = src[k]
            sample.t = r[ti]
            sample.tick = k
            sample.accel_v[:] = r[ai : ai + 12]
            sample.gyro_dps[:] = r[gi : gi + 3]
            sample.encoder_counts[:] = r[ei : ei + 2].astype(np.int64)
            sample.status = int(r[si])
            loop.step(sample, row)
            torque[k] = row[tq]
            rate[k] = row[rate_col]
            acc[k] = row[acc_col]
            stream.push(row)
    finally:
        summary = metric.summary()
        log.add_metadata("result", {k: json.dumps(v) for k, v in summary.items()})
        stream.close()
    recorded = StabilizationMetric(axis, settle)
    recorded.consume(src)
    keep = src[:, ti] - src[0, ti] >= settle
    rec_torque = src[:, tq]

    def rms(x) -> float:
        return float(np.sqrt(np.mean(x[keep] ** 2)))

    return {
        "log": str(out),
        "controller": controller,
        "axis": axis,
        "recorded_controller": run["controller"],
        "ticks": len(src),
        # open loop: the recorded motion did not respond to the replayed commands, so the
        # stabilization error is the recording's whatever the controller; what a replay
        # measures is the commands and the estimator on the same raw signals
        "recorded_stabilization_std_urad": recorded.summary()["stabilization_std_urad"],
        "torque_rms_nm": rms(torque),
        "recorded_torque_rms_nm": rms(rec_torque),
        "torque_difference_rms_nm": rms(torque - rec_torque),
        "torque_correlation": _correlation(torque[keep], rec_torque[keep]),
        "fused_rate_difference_rms_dps": math.degrees(rms(rate - src[:, rate_col])),
        "fused_accel_difference_rms_dps2": math.degrees(rms(acc - src[:, acc_col])),
    }


def _zeroed_loop(spec, controller: str, zeroing: dict) -> FusedLoop:
    """The fused loop with the offsets the recorded run's zeroing found (its metadata)."""
    loop = FusedLoop(spec, controller)
    if "accel_offset_v" in zeroing:
        loop.sensing.set_offsets(
            np.array(json.loads(zeroing["accel_offset_v"])), json.loads(zeroing["gyro_offset_dps"])
        )
    return loop


def _correlation(a: np.ndarray, b: np.ndarray) -> float | None:
    if len(a) < 2 or np.std(a) == 0 or np.std(b) == 0:
        return None
    return float(np.corrcoef(a, b)[0, 1])


def replay_publish(
    path: Path | str, speed: float = 1.0, rig_id: str | None = None, listen: str | None = None
) -> dict:
    """Republish the log's ticks as live telemetry at ``speed`` x real time."""
    from hil.record.telemetry import TelemetryPublisher

    ticks, meta, spec = load_logged_run(path)
    cfg = spec.telemetry.model_copy(
        update={k: v for k, v in (("rig_id", rig_id), ("listen", listen)) if v}
    )
    run = meta["run"]
    pub = TelemetryPublisher(
        cfg,
        {
            "state": "replay",
            "run_id": Path(path).stem,
            "controller": run["controller"],
            "profile": run["profile"],
            "axis": run["axis"],
            "rig": spec.name,
        },
        spec.loop.rate_hz,
    )
    rows = rows_of(ticks)
    pub.event("start", replay_of=str(path))
    step = max(1, int(spec.loop.rate_hz / 10))  # 100 ms of ticks per publish
    t0 = time.monotonic()
    try:
        for k in range(0, len(rows), step):
            due = t0 + rows[k, R.T] / speed - rows[0, R.T] / speed
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            pub.publish(rows[k : k + step])
    finally:
        pub.close("finished")
    return {
        "messages": pub.packer.seq,
        "samples": pub.packer.samples,
        "wall_s": time.monotonic() - t0,
    }
