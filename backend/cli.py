"""The ``shieldcare`` command line: ``compare`` (the paper reproduced), ``sweep`` (robustness),
``emulator`` (the software plant served as a board on a pseudo-terminal) and ``user add`` (a
user created from the shell, backend/auth/admin_cli.py).

``main(argv)`` returns the exit code: 0 done, 1 a run raised (reported, the rest completed),
2 bad arguments or input (one line on stderr, no traceback). Subcommands import their heavy
modules only when they run, so ``shieldcare --help`` stays quick.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from backend.control.safety import SafetyLimits

PROG = "shieldcare"


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _fail(prog: str, message: str) -> int:
    print(f"{prog}: error: {message}", file=sys.stderr)
    return 2


# -- argument types -------------------------------------------------------------------------
_LIMITS = SafetyLimits()  # the targets a caregiver may choose (backend/control/safety.py)


def number(
    lo: float, hi: float, unit: str = "", *, integer: bool = False, lo_open: bool = False
) -> Callable[[str], Any]:
    """An argparse type: a finite number within [lo, hi] (or (lo, hi] with ``lo_open``)."""
    kind = "an integer" if integer else "a number"
    span = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")

    def parse(text: str) -> Any:
        try:
            value: float = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {kind} in {span}, got {text!r}") from None
        if not math.isfinite(value) or value > hi or value < lo or (lo_open and value == lo):
            raise argparse.ArgumentTypeError(f"must be within {span}, got {text}")
        return value

    parse.__name__ = "integer" if integer else "number"
    return parse


def number_list(
    lo: float, hi: float, unit: str = "", *, lo_open: bool = False
) -> Callable[[str], tuple[float, ...]]:
    """An argparse type: comma-separated numbers, each as :func:`number` checks it."""
    one = number(lo, hi, unit, lo_open=lo_open)

    def parse(text: str) -> tuple[float, ...]:
        items = [s for s in (x.strip() for x in text.split(",")) if s]
        if not items:
            raise argparse.ArgumentTypeError("expected comma-separated numbers")
        return tuple(dict.fromkeys(float(one(s)) for s in items))

    return parse


def strategies(text: str) -> tuple[Any, ...]:
    """An argparse type: ``cic,avic,favic,avic_b110`` (or ``all``)."""
    from backend.experiments.compare import CompareError, parse_strategies

    try:
        return parse_strategies(text)
    except CompareError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


# -- the parser -----------------------------------------------------------------------------
def _add_run_arguments(p: argparse.ArgumentParser, default_strategies: str) -> None:
    """What compare and sweep share: patients, strategies, target, hold, seed, workers, json."""
    p.add_argument(
        "--patients",
        metavar="FILE",
        help="custom patients (JSON, docs/PATIENTS.md); default: the ten of the paper's Table 2",
    )
    p.add_argument(
        "--only", metavar="IDS", help="run only these patient ids (comma-separated), e.g. person1"
    )
    p.add_argument(
        "--strategies",
        type=strategies,
        default=default_strategies,
        metavar="LIST",
        help="comma-separated from cic, avic, favic, avic_b110, or all "
        f"(default {default_strategies})",
    )
    p.add_argument(
        "--target",
        type=number(_LIMITS.target_min_n, _LIMITS.target_max_n, "N"),
        default=None,
        metavar="N",
        help=f"target contact force, {_LIMITS.target_min_n:g}-{_LIMITS.target_max_n:g} N "
        "(default 6; the safety layer's range)",
    )
    p.add_argument(
        "--hold-s",
        type=number(0.0, 600.0, "s"),
        default=10.0,
        metavar="S",
        help="hold after the fit, s (default 10)",
    )
    p.add_argument(
        "--seed",
        type=number(0, 2**32 - 1, integer=True),
        default=0,
        metavar="N",
        help="plant seed (sensor noise, bias, breathing phase), shared by every run (default 0)",
    )
    p.add_argument(
        "--workers",
        type=number(1, 64, integer=True),
        default=2,
        metavar="N",
        help="worker processes (default 2)",
    )
    p.add_argument(
        "--no-lag-predictor",
        action="store_true",
        help="run the laws as the paper has them, without the sequencer's lag predictor "
        "(docs/CONTROL.md)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON document, nothing else")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description="ShieldCare: force control of the deformable shield (FAVIC), on the simulator.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    cmp = sub.add_parser(
        "compare",
        help="CIC, AVIC and FAVIC on the virtual patients, beside the paper's figures",
        description="Run every strategy on every virtual patient (fit the four joints, then "
        "hold) and print per-joint overshoot, RMSE, peak force and fit time beside the paper's "
        "figures.",
    )
    _add_run_arguments(cmp, "cic,avic,favic,avic_b110")
    cmp.add_argument(
        "--noise",
        type=number(0.0, 5.0, "N rms"),
        default=None,
        metavar="N_RMS",
        help="sensor noise, N rms (default: the plant's, 0.1)",
    )
    cmp.add_argument(
        "--tissue-scale",
        type=number(0.0, 10.0, lo_open=True),
        default=1.0,
        metavar="X",
        help="multiply every patient's tissue stiffness (default 1)",
    )
    cmp.add_argument(
        "--breathing-scale",
        type=number(0.0, 10.0),
        default=1.0,
        metavar="X",
        help="multiply every patient's breathing motion (default 1)",
    )
    cmp.add_argument(
        "--plot",
        metavar="DIR",
        help="write fig7_<patient>.png (tracking, strategies overlaid) and fig8_bars.png",
    )
    cmp.set_defaults(handler=_cmd_compare)

    sw = sub.add_parser(
        "sweep",
        help="robustness: tissue stiffness, breathing and sensor noise varied",
        description="Vary tissue stiffness, breathing and sensor noise one axis at a time from "
        "the default (plus the worst corners), or over the full grid, and report overshoot, "
        "force and fitted count per point.",
    )
    _add_run_arguments(sw, "favic")
    sw.add_argument(
        "--tissue",
        type=number_list(0.0, 10.0, lo_open=True),
        default=None,
        metavar="LIST",
        help="tissue scales (default 0.3,0.5,1,2,3)",
    )
    sw.add_argument(
        "--breathing",
        type=number_list(0.0, 10.0),
        default=None,
        metavar="LIST",
        help="breathing scales (default 1,3)",
    )
    sw.add_argument(
        "--noise",
        type=number_list(0.0, 5.0, "N rms"),
        default=None,
        metavar="LIST",
        help="sensor noise levels, N rms (default 0.1,0.3,0.5)",
    )
    sw.add_argument(
        "--grid",
        choices=("axes", "full"),
        default="axes",
        help="axes: one axis at a time plus the worst corners (default); full: product",
    )
    sw.set_defaults(handler=_cmd_sweep)
    _add_emulator(sub)
    from backend import serve_cli  # argparse only; its handler imports the service

    serve_cli.add_subcommand(sub)
    from backend.auth import admin_cli  # argparse only; its handler imports the database

    admin_cli.add_subcommand(sub)
    return parser


def _add_emulator(sub: Any) -> None:
    emu = sub.add_parser(
        "emulator",
        help="serve the software plant as the shield's board on a pseudo-terminal",
        description="Serve the software plant behind the board's wire protocol on a "
        "pseudo-terminal: prints its device path (/dev/pts/N) on the first line, then runs until "
        "SIGINT/SIGTERM. Point the service at it with --board serial --serial-port /dev/pts/N. "
        "See docs/DEVICE.md.",
    )
    emu.add_argument(
        "--patient", default="person1", metavar="ID", help="virtual patient (default person1)"
    )
    emu.add_argument(
        "--seed",
        type=number(0, 2**32 - 1, integer=True),
        default=0,
        metavar="N",
        help="plant seed (default 0)",
    )
    pace = emu.add_mutually_exclusive_group()
    pace.add_argument(
        "--realtime",
        dest="fast",
        action="store_false",
        help="a board cycle every 5 ms on absolute deadlines (default)",
    )
    pace.add_argument(
        "--fast",
        dest="fast",
        action="store_true",
        help="a board cycle per host command, or every 5 ms without one (as fast as the host)",
    )
    emu.add_argument(
        "--speed",
        type=number(0.0, 100.0, lo_open=True),
        default=1.0,
        metavar="X",
        help="with --realtime, the pace as a multiple of real time (default 1)",
    )
    emu.add_argument(
        "--protocol-version",
        type=number(0, 255, integer=True),
        default=None,
        metavar="N",
        help="protocol version to announce (default: this one; another makes hosts refuse it)",
    )
    emu.add_argument(
        "--link", metavar="PATH", help="keep a symlink at PATH pointing at the current pty"
    )
    emu.add_argument(
        "--control",
        metavar="PATH",
        help="UNIX socket for fault injection (device/emulator_control.py lists the commands)",
    )
    emu.add_argument(
        "--start-raised", action="store_true", help="start with the shield raised"
    )
    emu.add_argument(
        "--force-ceiling",
        type=number(0.0, 10.0, "N", lo_open=True),
        default=9.0,
        metavar="N",
        help="the board's own force ceiling (default 9, at most 10)",
    )
    emu.set_defaults(handler=_cmd_emulator)


# -- handlers -------------------------------------------------------------------------------
def _settings(args: argparse.Namespace, **extra: Any) -> Any:
    from backend.experiments.compare import DEFAULT_TARGET_N, RunSettings

    return RunSettings(
        target_n=args.target if args.target is not None else DEFAULT_TARGET_N,
        hold_s=args.hold_s,
        seed=args.seed,
        lag_predictor=not args.no_lag_predictor,
        **extra,
    )


def _plot_dir(text: str) -> Path:
    """The figure directory, created; ValueError with a one-line reason if unusable."""
    d = Path(text)
    if d.exists() and not d.is_dir():
        raise ValueError(f"--plot {text}: exists and is not a directory")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"--plot {text}: cannot create ({exc.strerror or exc})") from None
    if not os.access(d, os.W_OK):
        raise ValueError(f"--plot {text}: not writable")
    return d


def _cmd_compare(args: argparse.Namespace, prog: str) -> int:
    from backend.experiments import compare as c

    try:
        patients = c.select_patients(args.patients, args.only)
        plot_dir = _plot_dir(args.plot) if args.plot else None
    except (c.CompareError, ValueError) as exc:
        return _fail(prog, str(exc))
    settings = _settings(
        args,
        noise_rms_n=args.noise if args.noise is not None else c.DEFAULT_NOISE_RMS_N,
        tissue_scale=args.tissue_scale,
        breathing_scale=args.breathing_scale,
    )
    try:
        report = c.compare(
            patients,
            args.strategies,
            settings,
            workers=args.workers,
            plot_dir=plot_dir,
            patients_source=args.patients or "table2",
        )
    except OSError as exc:  # e.g. the figure directory vanished or filled up
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    print(c.dumps_json(report.to_document()) if args.json else c.format_report(report))
    return 1 if any(r["outcome"] == "error" for r in report.records) else 0


def _cmd_sweep(args: argparse.Namespace, prog: str) -> int:
    from backend.experiments import compare as c
    from backend.experiments import sweep as s

    try:
        patients = c.select_patients(args.patients, args.only)
    except c.CompareError as exc:
        return _fail(prog, str(exc))
    axes = s.SweepAxes(
        tissue=args.tissue or s.DEFAULT_TISSUE,
        breathing=args.breathing or s.DEFAULT_BREATHING,
        noise=args.noise or s.DEFAULT_NOISE,
    )
    points = s.full_grid(axes) if args.grid == "full" else s.axes_grid(axes)
    report = s.sweep(
        patients,
        args.strategies,
        points,
        _settings(args),
        workers=args.workers,
        patients_source=args.patients or "table2",
    )
    print(c.dumps_json(report.to_document()) if args.json else s.format_sweep(report))
    return 1 if report.errors else 0


def _cmd_emulator(args: argparse.Namespace, prog: str) -> int:
    from device.board_logic import BoardLogicConfig
    from device.emulator import Emulator, EmulatorConfig
    from device.emulator_control import serve
    from device.messages import PROTOCOL_VERSION

    config = EmulatorConfig(
        patient_id=args.patient,
        seed=args.seed,
        speed=None if args.fast else args.speed,
        protocol_version=PROTOCOL_VERSION if args.protocol_version is None
        else args.protocol_version,
        link_path=args.link,
        start_raised=args.start_raised,
        logic=BoardLogicConfig(force_ceiling_n=args.force_ceiling),
    )
    try:
        emulator = Emulator(config)
    except KeyError as exc:  # unknown patient
        return _fail(prog, str(exc.args[0]))
    try:
        return serve(emulator, args.control)
    except OSError as exc:  # no pty, or the --link / --control path is unusable
        return _fail(prog, str(exc))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``shieldcare`` console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a bad argument (already reported in one line)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    prog = f"{PROG} {args.command}"
    try:
        code: int = args.handler(args, prog)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `shieldcare compare | head`: the reader left, not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so the interpreter's final flush stays quiet
        return 141
    return code


if __name__ == "__main__":
    sys.exit(main())
