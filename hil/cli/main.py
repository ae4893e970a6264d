"""The operator CLI (click): ``hil run``, ``hil campaign``, ``hil report``, ``hil check``, ``hil
design``, ``hil identify``, ``hil analyze``, ``hil profiles``.

Bad input exits with code 2 and a message naming the file, the field, the value and the allowed
range, before any rig is built. Each command's module is imported when that command runs
(:class:`HilGroup`: ``hil --help`` lists them from :data:`COMMANDS` without importing numpy,
scipy, numba or zenoh); a test holds the listed help equal to each command's own.
"""

from __future__ import annotations

import os

import click

from hil import __version__
from hil.rig import stop as hil_stop
from hil.errors import ConfigError, EnvelopeExceeded, LoopFault, NoDriverError, RunSetupError
from hil.cli.common import (
    JSON_KEY,
    EXIT_FAULT,
    EXIT_STOPPED_BEFORE_ARMING,
    RIG_COMMANDS,
    fail,
    one_line,
)


COMMANDS: dict[str, tuple[str, str, str]] = {  # name: (module, attribute, short help)
    "abort": ("hil.cli.live", "abort_cmd", "Ask a running rig to go to the safe state."),
    "analyze": ("hil.cli.design", "analyze_group", "Offline analyses (no rig needed)."),
    "bench": (
        "hil.cli.bench",
        "bench_group",
        "Benchmarks that print figures (not pass/fail tests).",
    ),
    "bridge": (
        "hil.cli.live",
        "bridge_group",
        "Serve a rig's live telemetry to other tools.",
    ),
    "campaign": (
        "hil.cli.campaign",
        "campaign_cmd",
        "Run a test campaign: profiles x controllers x axes x seeds, then its report.",
    ),
    "check": (
        "hil.cli.files",
        "check",
        "Validate rig, profile, campaign and fault files without touching any hardware.",
    ),
    "design": (
        "hil.cli.design",
        "design",
        "Gains, margins, closed-loop stability and dynamic stiffness of each controller (3.4).",
    ),
    "fit": (
        "hil.cli.fit",
        "fit_cmd",
        "Fit the software plant to a bench's logs (output error), or check a fitted one.",
    ),
    "identify": (
        "hil.cli.identify",
        "identify_group",
        "Identification procedures on a rig (thesis 3.1, 3.2.1).",
    ),
    "monitor": (
        "hil.cli.live",
        "monitor_cmd",
        "The operator console (read-only): live per-axis error, rates, torque, timing, faults.",
    ),
    "profiles": ("hil.cli.files", "list_profiles", "List the shipped disturbance profiles."),
    "replay": (
        "hil.cli.logs",
        "replay_cmd",
        "Republish a recorded run to Zenoh for the console, or replay it offline through the loop.",
    ),
    "report": (
        "hil.cli.campaign",
        "report_cmd",
        "Write a campaign's report: the Table 3.2/4.2-style comparison with the thesis, a "
        "5-second stabilization-error trace per run and a bar chart per axis.",
    ),
    "rig": ("hil.cli.files", "rig_group", "Rig files: start your own from a shipped one."),
    "run": (
        "hil.cli.run",
        "run",
        "Run one stabilization test and report the thesis's figure of merit.",
    ),
    "salvage": (
        "hil.cli.logs",
        "salvage_cmd",
        "Turn a killed run's NAME.mcap.partial into a valid, indexed MCAP (every finished chunk).",
    ),
}


class HilGroup(click.Group):
    """Every command ends in exit 0, 2 (bad input, one message), 3 (stopped safely, one line)
    or 130 (stopped by a signal before anything was armed); a traceback only with --debug.

    Commands load lazily: a command's module is imported when it is invoked (or its own help is
    asked for), so ``hil --help`` and light commands do not pay for the heavy ones."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        import importlib

        module, attr, _help = COMMANDS[name]
        return getattr(importlib.import_module(module), attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        limit = formatter.width - 6 - max(len(n) for n in COMMANDS)
        rows = []
        for name in self.list_commands(ctx):
            text = COMMANDS[name][2]
            if len(text) > limit:
                text = text[: max(0, limit - 3)].rsplit(" ", 1)[0] + "..."
            rows.append((name, text))
        with formatter.section("Commands"):
            formatter.write_dl(rows)
        from hil.config.registry import CONTROLLER_GROUP, declared_names

        with formatter.section("Controllers (--controller; their tables: hil design)"):
            formatter.write_text(", ".join(declared_names(CONTROLLER_GROUP)))

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        ctx.meta[JSON_KEY] = (
            "--json" in args[: args.index("--")] if "--" in args else "--json" in args
        )
        return super().parse_args(ctx, args)

    def invoke(self, ctx: click.Context):
        debug = bool(ctx.params.get("debug")) or bool(os.environ.get("HIL_DEBUG"))
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, SystemExit):
            raise
        except click.UsageError as exc:  # a bad option or argument: one line (JSON with --json)
            where = exc.ctx.command_path if exc.ctx is not None else "hil"
            fail(f"{where}: {exc.format_message()} (see {where} --help)", exc.exit_code)
        except click.ClickException as exc:
            fail(f"hil: {exc.format_message()}", exc.exit_code)
        except click.Abort:
            fail("hil: aborted by the operator", EXIT_STOPPED_BEFORE_ARMING)
        except hil_stop.StopRequested as exc:
            fail(f"hil: {exc}", EXIT_STOPPED_BEFORE_ARMING)
        except KeyboardInterrupt:
            fail("hil: interrupted by the operator", EXIT_STOPPED_BEFORE_ARMING)
        except ConfigError as exc:
            fail(str(exc), file=exc.path, problems=exc.problems)
        except (RunSetupError, EnvelopeExceeded, NoDriverError) as exc:
            fail(f"hil: {one_line(exc)}")
        except LoopFault as exc:
            fail(f"hil: {exc.reason} (outputs at zero)", EXIT_FAULT)
        except OSError as exc:  # a path the command cannot read or write
            where = f"{exc.filename}: " if exc.filename else ""
            fail(f"hil: {where}{exc.strerror or exc}")
        except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback with --debug
            if debug:
                raise
            fail(
                f"hil: internal error, stopped: {type(exc).__name__}: {one_line(exc)} "
                "(a bug: rerun with --debug for the traceback)",
                EXIT_FAULT,
            )


@click.group(cls=HilGroup)
@click.version_option(__version__, prog_name="hil")
@click.option("--debug", is_flag=True, help="Show the traceback of an unexpected error.")
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """HIL rig software for 2-DOF line-of-sight stabilization benches."""
    hil_stop.install()  # idempotent: the console entry point did it before any import
    if ctx.invoked_subcommand in RIG_COMMANDS:
        hil_stop.flag_only()
    else:
        hil_stop.interruptible()


if __name__ == "__main__":
    main()
