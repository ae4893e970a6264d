"""``hil monitor``: the operator console, read-only, over Zenoh on loopback.

``--once --json`` prints one status snapshot (the rig's ``status`` queryable and its liveliness
token; ``{"state": "offline"}`` when no rig answers). Without it, a live terminal view (rich):
per axis the stabilization error (a scrolling trace of the last 5 s and its running std, urad),
rate and acceleration, torque as % of peak, the controller and profile, loop lateness and
compute time, telemetry losses, and faults highlighted. The session keeps reconnecting, so the
console may start before the run and outlives a rig restart.
"""

from __future__ import annotations

import collections
import json
import math
import threading
import time

import numpy as np

from hil.record.telemetry import decode, open_session, query_status

__all__ = ["open_session", "query_status", "render", "TelemetryView"]

SPARK = " ▁▂▃▄▅▆▇█"


ENDED = ("finished", "fault", "stopped")
"""How a run ends (its last status and event): a clean end, a fault of the rig (with its
reason), or a stop the operator asked for (a signal, Ctrl-C, ``hil abort``)."""


class TelemetryView:
    """What the console shows of one run, fed by the telemetry subscriber (one writer thread)
    and :meth:`follow` (the status query): a new run (a ``start`` event or another ``run_id``)
    clears everything of the last one; once the run has ended its end state stays shown, after
    the rig went offline too, until the next run starts."""

    def __init__(self, window_s: float = 5.0, rate_hz: float = 100.0) -> None:
        self._n = int(window_s * rate_hz)
        self.lock = threading.Lock()
        self.events: collections.deque = collections.deque(maxlen=8)
        self._reset(None)

    def _reset(self, run_id: str | None) -> None:
        self.run_id = run_id
        self.err: dict[str, collections.deque[float]] = {
            a: collections.deque(maxlen=self._n) for a in ("az", "el")
        }
        self.last = None
        self.messages = 0
        self.lost = 0
        self._seq: int | None = None
        self.ended: dict | None = None
        self.last_status: dict | None = None
        self.events.clear()

    def on_telemetry(self, sample) -> None:
        seq, rows = decode(sample.payload.to_bytes())
        with self.lock:
            if self._seq is not None and seq > self._seq + 1:
                self.lost += seq - self._seq - 1
            self._seq = seq
            self.messages += 1
            for r in rows:
                self.err["az"].append(float(r["az_stabilization_error"]))
                self.err["el"].append(float(r["el_stabilization_error"]))
            self.last = rows[-1] if len(rows) else self.last

    def on_event(self, sample) -> None:
        event = json.loads(sample.payload.to_bytes())
        if not isinstance(event, dict):
            return
        with self.lock:
            run_id = event.get("run_id")
            if event.get("event") == "start" and run_id != self.run_id:
                self._reset(run_id)
            elif event.get("event") in ENDED and run_id in (self.run_id, None):
                self.ended = event
            self.events.append(event)

    def follow(self, status: dict) -> dict:
        """The status to show, from the rig's answer: the current run's, or, once the rig is
        offline after a run, that run's last status with how it ended (``rig: offline``)."""
        with self.lock:
            run_id = status.get("run_id")
            if run_id and run_id != self.run_id:
                self._reset(run_id)  # a run this view has not shown: nothing of the last one
            if status.get("state") != "offline":
                self.last_status = dict(status)
                return status
            if self.last_status is None and self.ended is None:
                return status  # no run seen yet
            shown = dict(self.last_status or {"rig_id": status.get("rig_id")})
            shown |= {"rig": "offline", "alive": status.get("alive", False)}
            if self.ended is not None:
                shown |= {"state": self.ended["event"], "fault": self.ended.get("reason")}
                if "result" in self.ended:
                    shown["result"] = self.ended["result"]
            elif shown.get("state") not in ENDED:
                shown |= {"state": "offline", "fault": None, "lost_end": True}
            return shown


def nice_scale(peak: float) -> float:
    """The trace's full scale: the next of 1, 2, 5 x 10^k at or above ``peak`` (at least 1)."""
    peak = max(abs(peak), 1.0)
    k = math.floor(math.log10(peak))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10**k >= peak:
            return m * 10**k
    return 10.0 ** (k + 1)


def _spark(values, scale: float, width: int = 50) -> str:
    """The last values as a bar trace over -scale..+scale (a fixed scale, not the values' own
    min-max: 20 and 200 urad look different)."""
    if not values:
        return ""
    v = np.clip(np.asarray(values)[-width * 2 :: 2], -scale, scale)
    top = len(SPARK) - 1
    return "".join(SPARK[int(round((x + scale) / (2 * scale) * top))] for x in v)


def render(view: TelemetryView, status: dict, endpoint: str = ""):
    from rich.table import Table
    from rich.text import Text

    if status.get("state") == "offline" and view.messages == 0:
        return Text(f"waiting for rig {status.get('rig_id')} on {endpoint or 'its endpoint'} ...")

    who = (
        f" - run {status.get('run_id')} (pid {status.get('pid', '?')} on {status.get('host', '?')})"
        if status.get("run_id")
        else ""
    )
    t = Table(
        title=f"hil {status.get('rig_id')} - {status.get('state')} - "
        f"{status.get('controller', '?')} / {status.get('profile', '?')} / "
        f"{status.get('axis', '?')} - {status.get('elapsed_s', 0):.1f} s{who}",
        expand=True,
    )
    for col in (
        "axis",
        "error trace (5 s, urad: full scale, now)",
        "std urad",
        "rate deg/s",
        "accel deg/s^2",
        "torque % peak",
    ):
        t.add_column(col)
    with view.lock:
        last = view.last
        limits = status.get("torque_limit_nm", {"az": math.nan, "el": math.nan})
        for axis in ("az", "el"):
            e = list(view.err[axis])
            std = float(np.std(e) * 1e6) if len(e) > 1 else math.nan
            if last is not None:
                rate = math.degrees(float(last[f"{axis}_rate_fused"]))
                acc = math.degrees(float(last[f"{axis}_accel_fused"]))
                pct = 100 * abs(float(last[f"{axis}_torque"])) / limits.get(axis, math.nan)
            else:
                rate = acc = pct = math.nan
            style = "bold red" if pct >= 99 else ""
            urad = [x * 1e6 for x in e]
            scale = nice_scale(max((abs(x) for x in urad), default=1.0))
            now = f"{urad[-1]:+.1f}" if urad else "-"
            t.add_row(
                axis,
                f"{_spark(urad, scale)} +-{scale:g}, now {now}",
                f"{std:.1f}",
                f"{rate:.2f}",
                f"{acc:.1f}",
                Text(f"{pct:.0f}", style=style),
            )
        lat = f"{float(last['lateness_us']):.0f}" if last is not None else "-"
        comp = f"{float(last['compute_us']):.0f}" if last is not None else "-"
        foot = (
            f"lateness {lat} us, compute {comp} us; telemetry messages {view.messages}, "
            f"lost {view.lost}"
        )
        t.caption = foot
        state, reason = status.get("state"), status.get("fault")
        offline = " (rig now offline)" if status.get("rig") == "offline" else ""
        if state == "fault":
            t.caption += f"  [bold red]FAULT: {reason}[/]{offline}"
        elif state == "stopped":
            t.caption += f"  [bold yellow]STOPPED: {reason}; outputs at 0 V[/]{offline}"
        elif state == "finished":
            res = status.get("result") or {}
            value = res.get("stabilization_std_urad")
            figure = f": stabilization error std {value:.1f} urad" if value is not None else ""
            t.caption += f"  [bold green]FINISHED{figure}[/]{offline}"
        elif status.get("lost_end"):
            t.caption += "  [bold yellow]the rig went offline; how the run ended was not seen[/]"
    return t


def watch(rig_id: str, connect: str, config_file=None):
    """A session subscribed to the rig's telemetry and events, and the view they feed."""
    session = open_session(connect, config_file)
    view = TelemetryView()
    session.declare_subscriber(f"hil/{rig_id}/telemetry/loop", view.on_telemetry)
    session.declare_subscriber(f"hil/{rig_id}/events", view.on_event)
    return session, view


def run_console(
    rig_id: str,
    connect: str,
    config_file=None,
    refresh_s: float = 0.25,
    duration_s: float | None = None,
) -> None:
    from rich.live import Live

    session, view = watch(rig_id, connect, config_file)
    end = time.monotonic() + duration_s if duration_s else math.inf
    status = {"rig_id": rig_id, "state": "offline"}
    try:
        with Live(render(view, status, connect), refresh_per_second=4, screen=False) as live:
            next_query = 0.0
            while time.monotonic() < end:
                if time.monotonic() >= next_query:
                    status = view.follow(query_status(session, rig_id, timeout_s=0.5))
                    next_query = time.monotonic() + 1.0
                live.update(render(view, status, connect))
                time.sleep(refresh_s)
    except KeyboardInterrupt:
        pass
    finally:
        session.close()


def snapshot(view: TelemetryView, status: dict) -> dict:
    """One update of ``hil monitor --json`` (a JSON Lines object): the rig's status and what
    the telemetry shows (per-axis error std over the window and the latest error, urad; fused
    rate, deg/s; messages received and lost)."""
    out: dict = {"t": time.time(), "status": status, "messages": view.messages, "lost": view.lost}
    with view.lock:
        last = view.last
        for axis in ("az", "el"):
            e = list(view.err[axis])
            out[axis] = {
                "error_std_urad": float(np.std(e) * 1e6) if len(e) > 1 else None,
                "error_urad": float(e[-1] * 1e6) if e else None,
                "rate_dps": math.degrees(float(last[f"{axis}_rate_fused"]))
                if last is not None
                else None,
            }
    return out


def stream_json(
    rig_id: str,
    connect: str,
    config_file=None,
    every_s: float = 0.5,
    duration_s: float | None = None,
) -> None:
    """``hil monitor --json``: a JSON object per update on stdout, flushed, until the duration
    ends or Ctrl-C (a consumer such as ``jq`` sees each line at once)."""
    import sys

    session, view = watch(rig_id, connect, config_file)
    end = time.monotonic() + duration_s if duration_s else math.inf
    try:
        while time.monotonic() < end:
            status = view.follow(query_status(session, rig_id, timeout_s=0.5))
            sys.stdout.write(json.dumps(snapshot(view, status)) + "\n")
            sys.stdout.flush()
            time.sleep(every_s)
    except KeyboardInterrupt:
        pass
    finally:
        session.close()
