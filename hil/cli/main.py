"""The operator CLI (click): ``hil run``, ``hil campaign``, ``hil report``, ``hil check``, ``hil
design``, ``hil identify``, ``hil analyze``, ``hil profiles``.

Bad input exits with code 2 and a message naming the file, the field, the value and the allowed
range, before any rig is built.
"""

from __future__ import annotations

import os

import click

from hil.cli.run import run
from hil.cli.live import monitor_cmd, abort_cmd
from hil.cli.logs import replay_cmd, salvage_cmd
from hil.cli.files import check, list_profiles
from hil.cli.design import design, analyze_group
from hil.cli.identify import identify_group
from hil import __version__
from hil.rig import stop as hil_stop
from hil.config.envelope import EnvelopeExceeded
from hil.cli.bench import bench_group
from hil.cli.campaign import campaign_cmd, report_cmd
from hil.rig.factory import NoDriverError
from hil.loop.run import RunSetupError
from hil.loop.scheduler import LoopFault
from hil.config.validation import ConfigError
from hil.cli.common import (
    EXIT_FAULT,
    EXIT_STOPPED_BEFORE_ARMING,
    RIG_COMMANDS,
    fail,
    one_line,
)


class HilGroup(click.Group):
    """Every command ends in exit 0, 2 (bad input, one message), 3 (stopped safely, one line)
    or 130 (stopped by a signal before anything was armed); a traceback only with --debug."""

    def invoke(self, ctx: click.Context):
        debug = bool(ctx.params.get("debug")) or bool(os.environ.get("HIL_DEBUG"))
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.ClickException, SystemExit):
            raise
        except click.Abort:
            fail("hil: aborted by the operator", EXIT_STOPPED_BEFORE_ARMING)
        except hil_stop.StopRequested as exc:
            fail(f"hil: {exc}", EXIT_STOPPED_BEFORE_ARMING)
        except KeyboardInterrupt:
            fail("hil: interrupted by the operator", EXIT_STOPPED_BEFORE_ARMING)
        except ConfigError as exc:
            fail(str(exc))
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


main.add_command(run)
main.add_command(monitor_cmd)
main.add_command(abort_cmd)
main.add_command(replay_cmd)
main.add_command(salvage_cmd)
main.add_command(check)
main.add_command(list_profiles)
main.add_command(design)
main.add_command(analyze_group)
main.add_command(identify_group)
main.add_command(campaign_cmd)
main.add_command(bench_group)
main.add_command(report_cmd)


if __name__ == "__main__":
    main()
