"""The ``sonard`` command line (interfaces.md section 7).

Each subcommand lives in its own module with ``add_parser(subparsers)`` and ``run(args)``.
Errors a user can fix (configuration, input files) print one line naming the file, line or
key and exit 2.
"""

from __future__ import annotations

import sys

from sonard import earlystop


def _first_word(argv: Sequence[str]) -> str | None:
    """The first argument that is not an option: the subcommand's name, if any."""
    return next((a for a in argv if not a.startswith("-")), None)


def _install_early_stop(argv: list[str]) -> None:
    """``sonard run``: SIGTERM / SIGINT before the daemon's loop handlers are in place (while
    numpy, zenoh and the configuration load, or the session opens) exit 0, as a stop does
    (sonard/earlystop.py: also when Python drops the handler's exception inside an import)."""
    if _first_word(argv) == "run":
        earlystop.install()


_install_early_stop(sys.argv[1:])  # first of all: before the imports below take their time

import argparse  # noqa: E402
import importlib  # noqa: E402
import os  # noqa: E402
import re  # noqa: E402
from collections.abc import Sequence  # noqa: E402

from sonard import __version__  # noqa: E402
from sonard.errors import EnvironmentalError, SonardError  # noqa: E402

# one BLAS thread, set before numpy loads: the filter's matrices are small and a cycle is
# latency-bound; on a 2-core robot PC OpenBLAS' threads cost more in wake-ups than they
# save (a 160-state coupled SLAM update: p99 4.6 ms single-threaded, 80–120 ms threaded)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# module name → subcommand, in the order --help lists them
SUBCOMMANDS: tuple[tuple[str, str], ...] = (
    ("run", "run"),
    ("replay", "replay"),
    ("record", "record"),
    ("import", "import_"),
    ("check-config", "check_config"),
    ("sim", "sim"),
    ("sim-dualscan", "sim_dualscan"),
    ("emulate", "emulate"),
    ("plot", "plot"),
    ("watch", "watch"),
    ("faults", "faults"),
)

EXIT_BAD_INPUT = 2

_NUMBER_START = re.compile(r"^-[0-9.][^,]*,")  # a negative first component of a list


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    """``--pose -0.5,0,0`` → ``--pose=-0.5,0,0``: argparse takes a value that starts with '-'
    and is not a plain number for an option, so pose-like values would be refused."""
    out: list[str] = []
    args = list(argv)
    k = 0
    while k < len(args):
        tok = args[k]
        nxt = args[k + 1] if k + 1 < len(args) else None
        if tok.startswith("--") and "=" not in tok and nxt and _NUMBER_START.match(nxt):
            out.append(f"{tok}={nxt}")
            k += 2
            continue
        out.append(tok)
        k += 1
    return out


def chosen_command(argv: Sequence[str]) -> str | None:
    """The subcommand named first on the command line, when it is one of ours."""
    first = _first_word(argv)
    return first if first in dict(SUBCOMMANDS) else None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole command line, or (``only``) just that subcommand: each subcommand module
    loads what it needs (numpy, scipy, the simulator …), and all of them together take
    seconds to import that ``sonard faults list`` does not need."""
    parser = argparse.ArgumentParser(
        prog="sonard",
        description="Perception from a ring of wide-angle ultrasonic sensors.",
    )
    parser.add_argument("--version", action="version", version=f"sonard {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in SUBCOMMANDS:
        if only is None or name == only:
            importlib.import_module(f"sonard.cli.{module}").add_parser(sub)
    from sonard.cli.help import document

    document(parser)
    return parser



def main(argv: Sequence[str] | None = None) -> int:
    from sonard.cli.help import rename_old_options

    argv = rename_old_options(sys.argv[1:] if argv is None else argv)
    parser = build_parser(chosen_command(argv))
    args = parser.parse_args(_join_negative_values(argv))
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        code: int = args.handler(args)
    except EnvironmentalError as e:
        print(f"sonard {args.command}: error: {e}", file=sys.stderr)
        return 1
    except SonardError as e:
        print(f"sonard {args.command}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    return code


def entry() -> None:
    try:
        code = main()
    except BaseException:
        # a stop during ``sonard run``'s start-up raises SystemExit(0) wherever it lands; in
        # an extension module's initialisation that comes out as "ImportError: initialization
        # failed" (seen with scipy.signal under load): a stop it was, exit 0 as a stop does
        if earlystop.requested():
            e = sys.exc_info()[1]
            if not isinstance(e, SystemExit):
                print(f"sonard: stopped during start-up ({type(e).__name__}: {e})",
                      file=sys.stderr)
            sys.exit(0)
        raise
    sys.exit(code)
