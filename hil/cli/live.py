"""``hil monitor`` and ``hil abort``: the operator console and the remote safe stop, over Zenoh."""

from __future__ import annotations

import json
import sys
import time

import click

from hil.cli import options as opt
from hil.cli.common import (
    EXIT_FAULT,
    fail,
)


@click.command("monitor")
@opt.rig_id()
@opt.rig_endpoint()
@click.option("--once", is_flag=True, help="One status snapshot, then exit.")
@opt.as_json(
    "With --once: one status object. Without: JSON Lines, one object per update (status, "
    "per-axis error std and the latest fused rates, telemetry counts) until --duration or Ctrl-C."
)
@opt.number("--duration", 0.0, None, None, "Live view: stop after S seconds.", low_open=True)
def monitor_cmd(rig_id, connect, config_file, once, as_json, duration):
    """The operator console (read-only): live per-axis error, rates, torque, timing, faults."""
    try:
        from hil.record.telemetry import check_endpoint

        check_endpoint(connect, config_file)
        if once:
            if config_file is None and not _endpoint_listens(connect):
                status = {"rig_id": rig_id, "state": "offline", "alive": False}  # nothing there
            else:
                from hil.cli.monitor import open_session, query_status

                session = open_session(connect, config_file)
                try:
                    # until the rig's status queryable is known to the session (it answers at
                    # once then), at most the 0.3 s a fixed wait used to take
                    end = time.monotonic() + 0.3
                    _wait_connected(session, 0.3)
                    status = query_status(session, rig_id)
                    while status["state"] == "offline" and time.monotonic() < end:
                        time.sleep(0.02)
                        status = query_status(session, rig_id)
                finally:
                    session.close()
            click.echo(json.dumps(status) if as_json else plain_status(status))
            if status.get("state") == "fault":
                sys.exit(EXIT_FAULT)  # the rig reports a fault: a script's check fails
            return
        if as_json:
            from hil.cli.monitor import stream_json

            stream_json(rig_id, connect, config_file, duration_s=duration)
            return
        from hil.cli.monitor import run_console

        run_console(rig_id, connect, config_file, duration_s=duration)
    except ValueError as exc:
        fail(f"hil monitor: {exc}")


def plain_status(status: dict) -> str:
    """One line of ``key=value`` for ``--once`` without ``--json``: nested objects as
    ``key.sub=value``, numbers to 6 significant digits (``torque_limit_nm.el=1.82``)."""

    def items(prefix: str, value):
        if isinstance(value, dict):
            for k, v in value.items():
                yield from items(f"{prefix}.{k}" if prefix else str(k), v)
        elif isinstance(value, float):
            yield f"{prefix}={value:.6g}"
        elif value is None:
            yield f"{prefix}=-"
        else:
            yield f"{prefix}={value}"

    return "  ".join(items("", status))


def _endpoint_listens(connect: str) -> bool:
    """Whether something accepts TCP connections at a ``tcp/HOST:PORT`` endpoint (True for any
    other form: let Zenoh decide). A refused port answers at once, without a Zenoh session."""
    import socket

    if not connect.startswith("tcp/"):
        return True
    host, _, port = connect[4:].rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=0.2):
            return True
    except ValueError:
        return True  # not HOST:PORT: Zenoh's own error message
    except OSError:
        return False


def _wait_connected(session, timeout_s: float) -> None:
    """Until the session has a peer or router (the rig), at most ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        info = session.info
        if list(info.peers_zid()) or list(info.routers_zid()):
            return
        time.sleep(0.01)


@click.command("abort")
@opt.rig_id()
@opt.zenoh_config(True, "Your Zenoh config with your credentials (operator).")
@opt.number("--timeout", 0.5, 60, 5.0, "Seconds to wait for the rig's confirmation.", "timeout_s")
@opt.as_json("Print the rig's confirmation as one JSON object (or the error).")
def abort_cmd(rig_id, config_file, timeout_s, as_json):
    """Ask a running rig to go to the safe state. Exit 0 only when the rig confirms it is
    stopping; exit 2 when no rig accepted it (none running, abort not enabled there, or your
    credentials are not an operator's)."""
    from hil.record.telemetry import open_session

    key = f"hil/{rig_id}/command/abort"
    try:
        session = open_session(None, config_file)
    except ValueError as exc:
        fail(f"hil abort: {exc}")
    reply = None
    try:
        end = time.monotonic() + timeout_s
        while reply is None and time.monotonic() < end:  # connect and authenticate first
            for r in session.get(key, timeout=min(1.0, max(0.1, end - time.monotonic()))):
                if r.ok is not None:
                    reply = json.loads(r.ok.payload.to_bytes())
                    break
            if reply is None:
                time.sleep(0.2)
    finally:
        session.close()
    if not reply or not reply.get("accepted"):
        fail(
            f"hil abort: not accepted: no rig answered on {key} within {timeout_s:g} s "
            "(no run live, telemetry.abort off on the rig, or these credentials may not abort)"
        )
    if as_json:
        click.echo(json.dumps({"rig_id": rig_id} | reply))
        return
    click.echo(
        f"abort accepted by rig {rig_id} (run {reply.get('run_id')}, pid "
        f"{reply.get('pid')} on {reply.get('host')}): it is stopping"
    )


@click.group("bridge")
def bridge_group():
    """Serve a rig's live telemetry to other tools."""


@bridge_group.command("foxglove")
@opt.rig_id()
@opt.rig_endpoint()
@click.option(
    "--host", default="127.0.0.1", show_default=True, help="Address the WebSocket server binds."
)
@click.option(
    "--port",
    type=click.IntRange(0, 65535),
    default=8765,
    show_default=True,
    help="WebSocket port (0: any free port, printed at start).",
)
@click.option(
    "--allow-remote", is_flag=True, help="Allow a --host other than loopback (no authentication)."
)
@opt.number("--duration", 0.0, None, None, "Stop after S seconds.", low_open=True)
def bridge_foxglove_cmd(rig_id, connect, config_file, host, port, allow_remote, duration):
    """Foxglove WebSocket server for a rig's live telemetry, status and events: in Foxglove,
    "Open connection" -> Foxglove WebSocket -> ws://localhost:PORT (layout:
    tools/foxglove-live-layout.json). Ctrl-C stops it."""
    from hil.record.foxglove_bridge import FoxgloveBridge
    from hil.rig import stop

    stop.flag_only()  # Ctrl-C is how the bridge ends: it sets the flag the serve loop reads
    try:
        bridge = FoxgloveBridge(rig_id, connect, host, port, config_file, allow_remote)
    except (ValueError, OSError) as exc:  # a bad endpoint or config; the port taken
        fail(f"hil bridge foxglove: {exc}")
    click.echo(
        f"bridge: ws://{host}:{bridge.port} serves rig {rig_id} from {connect} "
        f"(channels /hil/telemetry, /hil/status, /hil/events); Ctrl-C stops",
        err=True,
    )
    t0 = time.monotonic()
    try:
        bridge.serve(stop.requested, duration)
    finally:
        bridge.close()
    why = f"signal {stop.requested()}" if stop.requested() else "duration reached"
    click.echo(
        f"bridge stopped ({why}) after {time.monotonic() - t0:.1f} s: "
        f"{bridge.samples} telemetry samples, {bridge.events} events served",
        err=True,
    )
