"""``hp-twin live``: the live twin to watch, with the bag recorded and the URLs to open.

Runs the launch file ``live_view.launch.yaml`` of hp_bringup (what ``hp-twin launch hp_bringup
live_view.launch.yaml bag:=... port:=...`` runs): the recorder, the road node looping a class C
road at real time, the simulator, a virtual truck with the strut monitor on it, the Foxglove
WebSocket bridge (``hp_live foxglove_bridge``) and the strut-health page
(``hp_live strut_health_page``). Prints where to look, then supervises the nodes like ``hp-launch``
(Ctrl-C stops everything and finishes the bag)::

    hp-twin live [--port 8765] [--page-port 8080] [--address 127.0.0.1] [--out runs/live-YYYYmmdd-HHMMSS]

Exit codes as ``hp-launch``: 0 clean stop, 1 a node failed, 2 bad options.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from hp_bag.process import stop_signals

from .launch import LaunchConfigError, Launcher, load_launch

__all__ = ["main", "urls"]

LAUNCH_FILE = "live_view.launch.yaml"


def layouts_dir() -> Path:
    """Where the Foxglove / Lichtblick layouts are installed (share/hp_live/layouts)."""
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("hp_live")) / "layouts"


def urls(address: str, port: int, page_port: int) -> list[str]:
    """The lines that tell the user what to open."""
    host = "127.0.0.1" if address in ("0.0.0.0", "::") else address
    return [
        f"strut-health page: open http://{host}:{page_port}/ in a browser",
        f"Foxglove / Lichtblick: open connection -> Foxglove WebSocket -> ws://{host}:{port}",
        f"  layouts to import: {layouts_dir()}/live_twin.json (ride), health_monitor.json (strut health)",
        f"  terminal: ros2_ws/hp-twin topic echo /twin/ride_state --once (ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')})",
    ]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hp-twin live", description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, default=8765, help="Foxglove WebSocket port (default 8765)")
    ap.add_argument("--page-port", type=int, default=8080,
                    help="port of the strut-health page (default 8080; its data use the next port)")
    ap.add_argument("--address", default="127.0.0.1",
                    help="bind address of the servers (default 127.0.0.1: this computer only; 0.0.0.0: the network)")
    ap.add_argument("--out", type=Path, help="run directory (default runs/live-YYYYmmdd-HHMMSS); the bag goes to OUT/bag")
    args = ap.parse_args(argv)
    for name, value in (("--port", args.port), ("--page-port", args.page_port)):
        if not 1 <= value <= 65534:
            print(f"hp-twin live: error: {name} {value}: expected 1 .. 65534", file=sys.stderr)
            return 2
    if args.port in (args.page_port, args.page_port + 1):
        print(f"hp-twin live: error: --port {args.port} clashes with --page-port {args.page_port} (the page uses it and "
              "the next port)", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / time.strftime("live-%Y%m%d-%H%M%S")
    if (out / "bag").exists():
        print(f"hp-twin live: error: --out {out}: {out / 'bag'} exists already", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    arguments = {"bag": str(out / "bag"), "port": str(args.port), "address": args.address,
                 "page_port": str(args.page_port), "page_data_port": str(args.page_port + 1)}
    try:
        spec = load_launch("hp_bringup", LAUNCH_FILE, arguments)
    except LaunchConfigError as err:
        print(f"hp-twin live: error: {err}", file=sys.stderr)
        return 2
    with stop_signals() as stop:
        launcher = Launcher(spec, log_dir=out / "logs", stop=stop)
        for line in urls(args.address, args.port, args.page_port):
            launcher.say(line)
        launcher.say(f"recording into {out / 'bag'}; Ctrl-C stops the twin and finishes the bag")
        return launcher.run()


if __name__ == "__main__":
    sys.exit(main())
