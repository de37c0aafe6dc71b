"""Command-line interface: ``mrm-codegen {generate,verify,simulate,spec}``.

User errors (bad spec, bad arguments, unwritable output) print one line to stderr and exit 2;
``verify`` exits 1 when a required condition is not PROVED. Ctrl-C (SIGINT) prints one line and exits
130, SIGTERM 143; either way the clean-up of an unfinished output runs (no temporary folder is left, the
previous output stays as it was).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path

from mrm_codegen import __version__, output
from mrm_codegen.errors import UserError


def _one_line(text: str) -> str:
    """Escape line breaks (from a file name or an argument) so every error stays one line."""
    return text.replace("\r", "\\r").replace("\n", "\\n")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse's default prints usage too)
        sys.stderr.write(f"mrm-codegen: error: {_one_line(message)}\n")
        raise SystemExit(2)


def _seconds(text: str) -> float:
    """A positive, finite duration (float() alone would accept 'nan', 'inf' and negatives)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive finite number of seconds, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mrm-codegen", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"mrm-codegen {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    gen = sub.add_parser("generate", help="generate embedded C and NumPy step functions")
    gen.add_argument("--spec", default=None, help="spec file (default: the shipped reference spec)")
    gen.add_argument("--out", default="generated", help="output folder (default: generated/)")
    gen.add_argument("--precision", choices=("double", "single", "both"), default="both",
                     help="C floating-point precision (default: both variants)")

    ver = sub.add_parser("verify", help="verify the paper's gain and stability conditions")
    ver.add_argument("--spec", default=None)
    ver.add_argument("--out", default="verify")

    sim = sub.add_parser("simulate", help="run the reference simulation of the paper's experiment")
    sim.add_argument("--spec", default=None)
    sim.add_argument("--out", default="simulation")
    sim.add_argument("--method", choices=("proposed", "baseline", "all"), default="all")
    sim.add_argument("--duration", type=_seconds, default=None, help="seconds (default: the spec's)")
    sim.add_argument("--quiet", action="store_true")

    chk = sub.add_parser("spec", help="validate a spec and print it in SI units")
    chk.add_argument("--spec", default=None)
    return parser


class Terminated(BaseException):
    """SIGTERM, raised where the program is, so that the clean-up of Ctrl-C runs too (the default action
    would kill the process and leave a temporary output folder behind)."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


@contextlib.contextmanager
def _sigterm_as_exception() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():  # signal handlers: main thread only
        yield
        return
    before = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL if before is None else before)


def main(argv: Sequence[str] | None = None) -> int:
    try:
        with _sigterm_as_exception():
            return _run(argv)
    except KeyboardInterrupt:
        sys.stderr.write("mrm-codegen: interrupted\n")
        return 130
    except Terminated:
        sys.stderr.write("mrm-codegen: terminated\n")
        return 143


def _run(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command in output.RECORDS:
            # --out first, before the command's imports (numpy, SymPy: most of a second); run_* checks again
            output.check_out(Path(args.out), args.out, output.RECORDS[args.command])
        if args.command == "spec":
            from mrm_codegen.spec import load_spec
            from mrm_codegen.spec.dump import dump_spec

            spec = load_spec(args.spec)
            sys.stdout.write(dump_spec(spec))  # TOML in SI units; reads back to the same Spec
            return 0
        if args.command == "generate":
            from mrm_codegen.generate import run_generate

            return run_generate(args.spec, args.out, args.precision)
        if args.command == "verify":
            from mrm_codegen.verify import run_verify

            return run_verify(args.spec, args.out)
        if args.command == "simulate":
            from mrm_codegen.simulate import run_simulate

            return run_simulate(args.spec, args.out, args.method, args.duration, args.quiet)
    except UserError as exc:
        sys.stderr.write(f"mrm-codegen: error: {_one_line(str(exc))}\n")
        return exc.exit_code
    return 2  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":
    raise SystemExit(main())
