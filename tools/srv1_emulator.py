"""``cachecons srv1-emulator``: serve emulated SRV-1 robots and an overhead camera.

The emulator is :mod:`platforms.srv1.emulator`; this only parses the command line.
"""

from __future__ import annotations

import argparse

from platforms.srv1.emulator import load_emulator_config, run_emulator


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "srv1-emulator",
        help="serve emulated SRV-1 robots and an overhead camera, backed by the simulator",
        description="Serve emulated SRV-1 robots (TCP, the Blackfin protocol) and an overhead "
        "camera (HTTP), backed by the pybullet simulator, on loopback, until Ctrl-C.",
    )
    p.add_argument("config", help="emulator config YAML (see configs/srv1/)")
    p.add_argument(
        "--write-platform-config",
        metavar="OUT.yaml",
        help="write the srv1 platform config that drives this emulator (and its homographies)",
    )
    p.add_argument("--for-seconds", type=float, metavar="S", help="stop after S seconds")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    cfg = load_emulator_config(args.config)
    return run_emulator(
        cfg, for_s=args.for_seconds, write_platform_config=args.write_platform_config
    )
