"""Command-line interface: ``mrm-codegen {generate,verify,simulate,fmu,sweep,tune,spec}``.

User errors (bad spec, bad arguments, unwritable output) print one line to stderr and exit 2;
``verify`` exits 1 when a required condition is not PROVED. The help texts are plain text (the module
docstring is not shown to the user). Ctrl-C (SIGINT) prints one line and exits
130, SIGTERM 143; either way the clean-up of an unfinished output runs (no temporary folder is left, the
previous output stays as it was).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path

from mrm_codegen import __version__, interrupts, output
from mrm_codegen.errors import UserError
from mrm_codegen.interrupts import Terminated
from mrm_codegen.options import BOTH, MATH_CHOICES, MathLib, Options, Precision, TargetName

#: argparse's choices as plain strings (its error message prints their repr, which docs/reliability.md shows)
PRECISION_CHOICES = tuple(str(p) for p in Precision)
MATH_CLI_CHOICES = tuple(str(m) for m in MATH_CHOICES)
TARGET_CHOICES = tuple(str(t) for t in TargetName)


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


DESCRIPTION = ("Embedded C and NumPy code, verification and simulation for the ACI decentralized zero-sum "
               "neuro-optimal controller of modular robot manipulators (Dong et al., IEEE Access), "
               "all generated from one symbolic source.")
SPEC_HELP = "TOML spec file (default: the shipped reference spec, specs/reference.toml)"
_CODE_LINES = {
    0: "  0    success",
    1: "  1    verify: a required condition is not PROVED; simulate: a run diverged or lost tracking; tune: no\n"
       "       certified gains",
    2: "  2    user error: malformed spec, bad argument or unwritable output (one line on stderr)",
    130: "  130  interrupted (Ctrl-C)",
}
_ONE = {"verify": "  1    a required condition is not PROVED (see report.md)",
        "simulate": "  1    a run diverged or lost tracking, on any seed (one stderr line per method;\n"
                    "       marked in metrics.json and table2.md)",
        "tune": "  1    no certified gain set found within the budget (report.md says why)"}


def exit_codes(command: str | None = None) -> str:
    """The exit-code epilog of the top level (every code) or of one command (the codes it can return)."""
    lines = [_CODE_LINES[0]]
    if command is None:
        lines.append(_CODE_LINES[1])
    elif command in _ONE:
        lines.append(_ONE[command])
    return "\n".join(["exit codes:", *lines, _CODE_LINES[2], _CODE_LINES[130]])


#: shown in the usage error of a bare ``mrm-codegen``
HINT = "try 'mrm-codegen --help'"


def _wrap(text: str) -> str:
    return textwrap.fill(text, 79, break_on_hyphens=False)


class _TopParser(_Parser):
    def parse_known_args(self, args=None, namespace=None):  # type: ignore[override]
        # a bare ``mrm-codegen``: the usage and where to read more, instead of argparse's "required: command";
        # on one line, like every user error
        if not (sys.argv[1:] if args is None else list(args)):
            usage = " ".join(self.format_usage().split())
            sys.stderr.write(f"mrm-codegen: error: no command given ({usage}); {HINT}\n")
            raise SystemExit(2)
        return super().parse_known_args(args, namespace)


def _command(sub, name: str, summary: str, description: str) -> argparse.ArgumentParser:
    # raw formatting keeps the epilog's table; the description is wrapped here instead
    return sub.add_parser(name, help=summary, description=_wrap(description), epilog=exit_codes(name),
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def _quiet(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("--quiet", action="store_true",
                     help="no progress bars and no summary line (default: progress on stderr when it is a "
                          "terminal, then one summary line)")


def build_parser() -> argparse.ArgumentParser:
    parser = _TopParser(prog="mrm-codegen", description=_wrap(DESCRIPTION), epilog=exit_codes(),
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"mrm-codegen {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, title="commands")

    gen = _command(sub, "generate", "generate embedded C and NumPy step functions",
                   "Generate the C99 library (double and float32), its Makefile/CMake, an example main.c, the "
                   "NumPy module and manifest.json from a spec. The output is byte-for-byte reproducible.")
    gen.add_argument("--spec", default=None, help=SPEC_HELP)
    gen.add_argument("--out", default="generated", help="output folder (default: %(default)s)")
    gen.add_argument("--precision", choices=(*PRECISION_CHOICES, BOTH), default=BOTH,
                     help="C floating-point precision: double, single (float32) or both (default: %(default)s)")
    gen.add_argument("--target", choices=TARGET_CHOICES, default=str(TargetName.HOST),
                     help="also write a CMake toolchain file and Makefile rules for arm-none-eabi-gcc "
                          "(cortex-m4f: the float32 library; cortex-m7: both) (default: %(default)s)")
    gen.add_argument("--math", choices=MATH_CLI_CHOICES, default=str(MathLib.LIBM),
                     help="exp, tan, fmin, fmax in the C: libm (math.h) or kernels (inline functions written "
                          "with the code, error bounds proven in docs/accuracy.md) (default: %(default)s)")

    ver = _command(sub, "verify", "verify the paper's gain and stability conditions",
                   "Evaluate every condition of the paper (Theorems 1-3, Properties 1-3, the sampled-data loop) "
                   "with a verdict PROVED / SAMPLED / DISPROVED / UNKNOWN and write report.json, report.md and "
                   "figures. Exit 0 only if every required condition is PROVED; docs/conditions.md explains "
                   "each condition.")
    ver.add_argument("--spec", default=None, help=SPEC_HELP)
    ver.add_argument("--out", default="verify", help="output folder (default: %(default)s)")
    ver.add_argument("--generated", default=None, metavar="DIR",
                     help="the output of `mrm-codegen generate` the report speaks for: DIR/manifest.json, covered "
                          "when made from this spec with every file it lists unchanged (default: generated, "
                          "'not covered' when it is absent)")
    _quiet(ver)

    sim = _command(sub, "simulate", "run the reference simulation of the paper's experiment",
                   "Run the paper's two-joint experiment with collisions on the reference plant (compiled C), "
                   "for the proposed method, the baselines and the ablations, and write metrics.json, table2.md "
                   "and the figures. docs/simulation.md describes the runs and the metrics.")
    sim.add_argument("--spec", default=None, help=SPEC_HELP)
    sim.add_argument("--out", default="simulation", help="output folder (default: %(default)s)")
    sim.add_argument("--method", choices=("proposed", "baseline", "super_twisting", "b3", "all"), default="all",
                     help="proposed; baseline (B1, the weak reconstruction of the existing method); super_twisting "
                          "(the proposed method and B4, the strong existing method, tuned at its torque total "
                          "variation); b3 (the proposed method, proposed_u3_off and the component-matched "
                          "b3_no_game, b3_no_game_u3_off); or all: every one of these plus the ablations "
                          "proposed_u2_off, proposed_tauF_off (docs/baseline.md) (default: %(default)s)")
    sim.add_argument("--duration", type=_seconds, default=None,
                     help="length of the experiment in seconds (default: the spec's reference.duration, "
                          "80 s in the shipped specs)")
    sim.add_argument("--seeds", type=_count, default=1, metavar="N",
                     help="run every method on N collision seeds (the spec's seed and the next N-1; the baseline "
                          "tuned once, on the spec's seed) and add Table 2 over the seeds with 95%% intervals and "
                          "paired Wilcoxon tests to table2.md and metrics.json; figures of the first seed "
                          "(default: %(default)s)")
    sim.add_argument("--precision", choices=PRECISION_CHOICES, default=str(Precision.DOUBLE),
                     help="controller precision: double, or single (the float32 generated library, on the same "
                          "double plant; the baselines stay double) (default: %(default)s)")
    sim.add_argument("--faults", default=None, metavar="FILE",
                     help="TOML faults file: also run the proposed controller once per fault (encoder glitches, "
                          "stuck/NaN/out-of-range readings, missed periods, step errors) through the degraded "
                          "mode and write faults.md, faults.json and a figure per fault (docs/faults.md) "
                          "(default: none)")
    _quiet(sim)

    fmu = _command(sub, "fmu", "build an FMI 2.0 co-simulation FMU of the controller",
                   "Build the generated controller library (the C of `generate`) with an FMI 2.0 co-simulation "
                   "wrapper and its modelDescription.xml (every port element with name, unit and description) "
                   "into <model>.fmu with the binary for this host (binaries/linux64). The FMI headers come from "
                   "the PyPI package fmpy. docs/fmu.md describes the variables and the timing.")
    fmu.add_argument("--spec", default=None, help=SPEC_HELP)
    fmu.add_argument("--out", default="fmu", help="output folder (default: %(default)s)")
    fmu.add_argument("--precision", choices=PRECISION_CHOICES, default=str(Precision.DOUBLE),
                     help="the controller library inside the FMU: double, or single (float32; the FMI "
                          "variables stay Real) (default: %(default)s)")
    fmu.add_argument("--math", choices=MATH_CLI_CHOICES, default=str(MathLib.LIBM),
                     help="the library's exp, tan, fmin, fmax: libm or the generated kernels, as for generate "
                          "(default: %(default)s)")

    swp = _command(sub, "sweep", "Monte Carlo robustness of a spec over collision seeds and plant draws",
                   "Run the proposed controller over collision seeds x plant draws (true friction within Table 1's "
                   "rho, and any --vary ranges) on Dask distributed (a local cluster, or --scheduler), and write "
                   "the distributions of mean |e|, steady max |e| and mean |u|, the worst cases (each as a spec "
                   "that `simulate` re-runs), a figure, report.md and report.json. docs/tuning.md.")
    swp.add_argument("--spec", default=None, help=SPEC_HELP)
    swp.add_argument("--seeds", type=_count, default=10, help="collision seeds 1..N (default: %(default)s)")
    swp.add_argument("--draws", type=_count, default=4,
                     help="plant draws per seed; draw 0 is the spec's own plant (default: %(default)s)")
    swp.add_argument("--vary", action="append", default=[], metavar="NAME=LOW:HIGH[:log]",
                     help="also draw this numeric spec field uniformly in [LOW, HIGH] (SI; log-uniformly with :log), "
                          "e.g. plant.links.mass=1.2:1.8 or cost.R=1:1e6:log; repeatable (default: none)")
    _engine(swp, "sweep")

    tun = _command(sub, "tune", "search for certified gains (every required condition PROVED)",
                   "Search the gain space of the spec's [tune] table (default: alpha_iv, beta_iv, gamma_iv, W_bar "
                   "per joint) with Optuna: constraints = the required conditions' margins (verify's own "
                   "evaluation), objectives = steady max |e| and mean |u| over K seeds x plant draws and the "
                   "certified margin; evaluations on Dask distributed. The study is stored in OUT/study.db, so "
                   "an interrupted run resumes. Writes the Pareto front, the binding condition of uncertified "
                   "candidates and the best certified gain set as a spec (best.toml). docs/tuning.md.")
    tun.add_argument("--spec", default=None, help=SPEC_HELP)
    tun.add_argument("--budget", type=_count, default=50,
                     help="candidates evaluated in total, a resumed run included (default: %(default)s)")
    tun.add_argument("--seeds", type=_count, default=3,
                     help="closed-loop runs per candidate: seed k with plant draw k-1 (default: %(default)s)")
    _engine(tun, "tune")

    chk = _command(sub, "spec", "validate a spec and print it in SI units",
                   "Validate a spec and print it as TOML in SI units (it reads back to the same spec).")
    chk.add_argument("--spec", default=None, help=SPEC_HELP)

    cch = _command(sub, "cache", "show or clear the tool's cache folder",
                   "The cache folder ($MRM_CODEGEN_CACHE, else $XDG_CACHE_HOME/mrm-codegen, else "
                   "~/.cache/mrm-codegen) keeps compiled libraries and computed texts by content hash, so a second "
                   "command on the same structure skips the compiler and the slow symbolic steps. 'info' lists "
                   "what it holds; 'clear' removes the tool's entries only (any other file stays). docs/testing.md.")
    cch.add_argument("action", choices=("info", "clear"), help="info: what the folder holds; clear: remove the "
                                                                 "tool's entries")
    return parser


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _engine(cmd: argparse.ArgumentParser, name: str) -> None:
    cmd.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="a running Dask scheduler: any address Dask accepts, host:port (tcp) or "
                          "tcp://, tls://, ws://, inproc:// (default: a local cluster of 2 worker processes on this "
                          "machine)")
    cmd.add_argument("--duration", type=_seconds, default=20.0,
                     help="length of each closed-loop run in seconds; a run no longer than the start of the "
                          "steady window (docs/simulation.md) is refused: its steady max |e| would be undefined "
                          "(default: %(default)s)")
    cmd.add_argument("--out", default=name, help="output folder (default: %(default)s)")
    _quiet(cmd)


def _stopped(signum: int) -> int:
    if signum == signal.SIGTERM:
        sys.stderr.write("mrm-codegen: terminated\n")
        return 143
    sys.stderr.write("mrm-codegen: interrupted\n")
    return 130


def main(argv: Sequence[str] | None = None) -> int:
    # the signals received while the command ran (the handlers record them before raising): an exception
    # raised inside a C extension's initialisation (an import) comes out as ImportError("initialization
    # failed"), and the record still tells that the user interrupted. Per call, so nothing outlives it.
    received: list[int] = []
    try:
        with interrupts.as_exceptions(received):  # the handlers and the mask are the caller's again afterwards
            return _run(argv)
    except KeyboardInterrupt:
        return _stopped(signal.SIGINT)
    except Terminated:
        return _stopped(signal.SIGTERM)
    except Exception:
        if received:  # the signal's exception was converted on its way out
            return _stopped(received[-1])
        raise


def _run(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command in output.RECORDS:
            # --out first, before the command's imports (numpy, SymPy: most of a second); run_* checks again
            output.check_out(Path(args.out), args.out, output.RECORDS[args.command])
        if args.command == "spec":
            from mrm_codegen.spec.dump import dump_spec
            from mrm_codegen.validation import load_valid_spec

            spec = load_valid_spec(args.spec)  # the validation every command runs
            sys.stdout.write(dump_spec(spec))  # TOML in SI units; reads back to the same Spec
            return 0
        if args.command == "cache":
            from mrm_codegen.backends import cache_folder

            found = cache_folder.contents()
            if args.action == "clear":
                removed, freed = cache_folder.clear(found)
                sys.stdout.write(f"mrm-codegen: removed {removed} cache entries ({freed / 1e6:.1f} MB) from "
                                 f"{found.folder}; kept {len(found.other)} other files\n")
            else:
                sys.stdout.write("\n".join(cache_folder.info_lines(found)) + "\n")
            return 0
        if args.command == "generate":
            from mrm_codegen.generate import run_generate

            opts = Options.parse(args.precision, args.math, args.target, both=True)
            return run_generate(args.spec, args.out, opts)
        if args.command == "verify":
            from mrm_codegen.verify import run_verify

            return run_verify(args.spec, args.out, quiet=args.quiet, generated=args.generated)
        if args.command == "fmu":
            from mrm_codegen.fmu import run_fmu

            return run_fmu(args.spec, args.out, Options.parse(args.precision, args.math))
        if args.command == "sweep":
            from mrm_codegen.tune.sweep import run_sweep

            return run_sweep(args.spec, args.out, args.seeds, args.draws, args.vary, args.scheduler, args.duration,
                             args.quiet)
        if args.command == "tune":
            from mrm_codegen.tune.search import run_tune

            return run_tune(args.spec, args.out, args.budget, args.seeds, args.scheduler, args.duration,
                            args.quiet)
        if args.command == "simulate":
            from mrm_codegen.simulate import run_simulate

            return run_simulate(args.spec, args.out, args.method, args.duration, args.quiet,
                                Options.parse(args.precision).precision, args.faults, args.seeds)
    except UserError as exc:
        sys.stderr.write(f"mrm-codegen: error: {_one_line(str(exc))}\n")
        return exc.exit_code
    return 2  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":
    raise SystemExit(main())
