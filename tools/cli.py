"""The ``cachecons`` command: one subcommand per tool.

Every error a user can cause (a bad config or click file, a path that cannot
be written, a platform that refuses the trial) is one line on stderr and exit
status 2; any other exception is a bug, one line saying "internal error" and
status 1 (its traceback too with ``-v``); Ctrl-C, even during the imports, is
one line and status 130.  Only
this module's standard-library imports run before ``main``'s guard, so that a
Ctrl-C while numpy or pybullet load is caught too.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import traceback
from collections.abc import Sequence


def build_parser() -> argparse.ArgumentParser:
    from tools import behaviours_cmd, srv1_emulator, trial
    from tools.calibration import calibrate, sim_calibrate, synth
    from tools.experiments import report, rescore, sweep
    from tools.viewer import server

    p = argparse.ArgumentParser(
        prog="cachecons",
        description="Swarm robotic object sorting by cache consensus.",
    )
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    calibrate.add_parser(sub)
    synth.add_parser(sub)
    sim_calibrate.add_parser(sub)
    trial.add_parser(sub)
    behaviours_cmd.add_parser(sub)
    sweep.add_parser(sub)
    rescore.add_parser(sub)
    report.add_parser(sub)
    srv1_emulator.add_parser(sub)
    server.add_parser(sub)
    _add_fit_sensor(sub)
    for command in sub.choices.values():  # -v also works after the subcommand
        command.add_argument(
            "-v", "--verbose", action="count", default=argparse.SUPPRESS, help="more log output"
        )
    return p


def _add_fit_sensor(sub: argparse._SubParsersAction) -> None:
    """``cachecons fit-sensor``: :func:`tools.calibration.sensor_fit.run`, with its options."""
    from tools.calibration import sensor_fit

    p = sub.add_parser(
        "fit-sensor",
        help="fit the SRV-1 camera sensor model to the real robots' grid images "
        "(writes its YAML and a side-by-side figure)",
        description=sensor_fit.DESCRIPTION
        + "  The default paths are relative to the working directory: run it from the "
        "project's folder.",
    )
    sensor_fit.add_arguments(p)
    p.set_defaults(func=lambda args: sensor_fit.run(args, p))


def pin_numerical_threads() -> None:
    """Size the BLAS and OpenMP thread pools to one thread, unless the user chose.

    It must run before numpy loads.  The simulator's matrix products are small
    (the projected camera's is ``(2R, 3) @ (3, 5763)``), and with 64 robots
    OpenBLAS splits it over the cores: waking its threads costs more than the
    product, and its waiting threads slow the rest of the step on a 2-core
    machine (``docs/design/speed.md``).  Sweep workers run pinned the same way.
    """
    from tools.experiments.worker import THREAD_ENV

    for name in THREAD_ENV:
        os.environ.setdefault(name, "1")


def main(argv: Sequence[str] | None = None) -> int:
    command = "cachecons"
    verbose = False
    try:
        pin_numerical_threads()
        parser = build_parser()
        args = parser.parse_args(argv)
        command = f"cachecons {args.command}"
        verbose = args.verbose > 0
        logging.basicConfig(
            level=logging.WARNING - 10 * min(args.verbose, 2),
            format="%(levelname)s %(name)s: %(message)s",
        )
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        message = user_error_message(e)
        if message is not None:
            print(f"{command}: error: {message}", file=sys.stderr)
            return 2
        if verbose:
            traceback.print_exception(e, file=sys.stderr)
        what = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
        hint = "" if verbose else " (run with -v for the traceback)"
        print(f"{command}: internal error: {what}{hint}", file=sys.stderr)
        return 1


def user_error_message(e: BaseException) -> str | None:
    """The one-line message of an error the user can cause, or None for a bug.

    The project's own error classes carry a message naming the file and the
    field: bad input (:class:`visionmap.errors.InputError`: configs, clicks,
    palettes, calibrations, placements), an unknown plugin name, a resume
    that does not replay, robots that do not answer or a platform that lost
    its world.  An ``OSError`` is said as its path and the system's reason.
    Any other exception, a plain ``ValueError`` included, is a bug."""
    if isinstance(e, OSError):
        where = e.filename if e.filename is not None else ""
        reason = e.strerror or str(e)
        return f"{where}: {reason}" if where else reason
    from behaviours.registry import RegistryError
    from tools.trial import ReplayMismatch
    from visionmap.errors import InputError

    ours: tuple[type[BaseException], ...] = (InputError, RegistryError, ReplayMismatch)
    # The srv1 platform's, if it was loaded (an error cannot come from a module never imported).
    client, platform = (sys.modules.get(f"platforms.srv1.{m}") for m in ("client", "platform"))
    ours += (client.SRV1Error,) if client is not None else ()
    ours += (platform.WorldLost,) if platform is not None else ()
    return str(e) if isinstance(e, ours) else None


def entry() -> None:
    """The console script: ``main`` with its exit status.

    After Ctrl-C the process ends with ``os._exit`` once its output is
    flushed: CPython remembers a KeyboardInterrupt that arrives while an
    extension module runs Python code during its import (pybullet, cv2), and
    would end the process by SIGINT (status -2) even though ``main`` caught
    it.  Everything a trial writes is already on disk by then."""
    code = main()
    if code == 130:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    entry()
