"""``shieldcare serve``: the service (uvicorn + the control loop) from the command line."""

from __future__ import annotations

import argparse
import logging
import socket
import sys
from typing import Any

from pydantic import ValidationError


def add_subcommand(sub: Any) -> None:
    """Register ``serve`` on the CLI's subparsers."""
    p = sub.add_parser(
        "serve",
        help="run the service: REST + WebSocket API, control loop, web UI",
        description="Start the service. Settings: these flags, then SHIELDCARE_* environment "
        "variables, then the TOML file named by SHIELDCARE_CONFIG, then the defaults (simulator "
        "board, 127.0.0.1:8000, data in ~/.local/share/shieldcare). See docs/API.md.",
    )
    p.add_argument("--board", choices=("sim", "serial"), help="sim (default) or serial")
    p.add_argument("--serial-port", metavar="PATH", help="the STM32's serial device")
    p.add_argument("--host", metavar="H", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, metavar="P", help="TCP port (default 8000)")
    p.add_argument("--data-dir", metavar="DIR", help="data directory (database, logs)")
    p.add_argument("--log-level", default="info",
                   choices=("critical", "error", "warning", "info", "debug"))
    p.set_defaults(handler=run)


def run(args: argparse.Namespace, prog: str) -> int:
    """Build the settings, the app, and serve until SIGINT/SIGTERM."""
    import uvicorn

    from backend.app import create_app
    from backend.settings import Settings
    from device.board import BoardError

    overrides: dict[str, Any] = {
        k: v for k, v in {
            "board": args.board, "serial_port": args.serial_port, "host": args.host,
            "port": args.port, "data_dir": args.data_dir,
        }.items() if v is not None
    }
    try:
        settings = Settings(**overrides)
    except (ValidationError, ValueError) as exc:
        print(f"{prog}: error: bad settings: {_one_line(exc)}", file=sys.stderr)
        return 2
    logging.basicConfig(level=args.log_level.upper(),
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    app = create_app(settings)
    print(f"ShieldCare on http://{settings.host}:{settings.port}/ ({settings.board} board, "
          f"database {settings.db_url})", flush=True)
    try:
        sock = listening_socket(settings.host, settings.port, settings.socket_sndbuf_bytes)
    except OSError as exc:
        print(f"{prog}: error: cannot listen on {settings.host}:{settings.port}: "
              f"{exc.strerror or exc}", file=sys.stderr)
        return 1
    config = uvicorn.Config(app, log_level=args.log_level, ws_max_size=64 * 1024,
                            timeout_graceful_shutdown=3)
    try:
        uvicorn.Server(config).run(sockets=[sock])
    except BoardError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    finally:
        sock.close()
    return 0


def listening_socket(host: str, port: int, sndbuf: int) -> socket.socket:
    """The TCP socket the service listens on. Its send buffer is fixed at ``sndbuf`` (the
    connections inherit it) instead of growing to megabytes: a WebSocket client that stops
    reading then fills it in seconds, its sends block, and it is dropped (live_routes.py)."""
    family, kind, proto, _, addr = socket.getaddrinfo(
        host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)[0]
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    if sndbuf:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, sndbuf)
    sock.bind(addr)
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def _one_line(exc: Exception) -> str:
    if isinstance(exc, ValidationError):
        return "; ".join(
            f"{'.'.join(str(p) for p in e['loc']) or 'settings'}: {e['msg']}" for e in exc.errors()
        )
    return str(exc)
