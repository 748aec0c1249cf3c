"""``avos-web``: browse and replay the runs under outputs/ in the browser (docs/web.md)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="avos-web", description="Replay recorded avos runs in the browser "
                                 "(fly a task yourself with `avos agent=human`).")
    ap.add_argument("--outputs", action="append", default=None, metavar="DIR",
                    help="a directory of run dirs to serve (repeatable; default: outputs)")
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1; others are warned about)")
    ap.add_argument("--port", type=int, default=8766, help="TCP port (default 8766; 0: any free port)")
    args = ap.parse_args(argv)
    roots = [Path(p) for p in (args.outputs or ["outputs"])]
    missing = [str(p) for p in roots if not p.is_dir()]
    if missing:
        print(f"avos-web: error: --outputs {missing[0]} is not a directory", file=sys.stderr)
        sys.exit(2)
    if not 0 <= args.port <= 65535:
        print(f"avos-web: error: --port {args.port}: valid 0..65535", file=sys.stderr)
        sys.exit(2)
    from avos_core.errors import AvosError
    from avos_plugins.web.server import Server, create_app

    try:
        server = Server(create_app(None, roots), args.host, args.port)
    except AvosError as exc:
        print(f"avos-web: error: {exc}", file=sys.stderr)
        sys.exit(2)
    host = f"[{args.host}]" if ":" in args.host else args.host
    print(f"avos web: replay at http://{host}:{server.port}/replay (Ctrl-C to quit)", file=sys.stderr)
    try:
        while server.thread.is_alive():
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
