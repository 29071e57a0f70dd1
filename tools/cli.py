"""The ``cachecons`` command: one subcommand per tool."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from visionmap.calibration import CalibrationInputError
from visionmap.palette import PaletteError


def build_parser() -> argparse.ArgumentParser:
    from tools import calibrate, sim_calibrate, synth, trial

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
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args) or 0)
    except (CalibrationInputError, PaletteError, ValueError) as e:
        print(f"cachecons {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"cachecons {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
