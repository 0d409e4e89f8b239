"""The `isp` command line (see the contract).

Each sub-command lives in its own module with ``add_parser(subparsers)`` and
``run(args) -> int``. Bad input raises ``UserError``; it is printed as a single
``isp: error: ...`` line on stderr and the exit status is 2.
"""
from __future__ import annotations

import argparse
import importlib
import re
import signal
import sys
import warnings

from .errors import UserError, handled

#: The sub-commands, in the order `isp --help` lists them: name, module, and the help
#: line the module's ``add_parser`` gives it (tests/test_cli_startup.py holds the two
#: alike), so that `isp --help` lists them all without importing one.
COMMANDS = (
    ("derive", "isp_codegen.commands.derive", "regenerate generated/ from derive/ (needs SymPy)"),
    ("gimbals", "isp_codegen.commands.gimbals", "list the gimbal presets, one line each"),
    ("gimbal", "isp_codegen.commands.gimbal", "a gimbal file from a URDF, or a gimbal as URDF"),
    ("config", "isp_codegen.commands.config", "print the default configuration (TOML) to start from"),
    ("simulate", "isp_codegen.commands.simulate", "one closed-loop run of a controller"),
    ("compare", "isp_codegen.commands.compare",
     "every controller on the same motion: the paper's Table 1 beside ours"),
    ("bench", "isp_codegen.commands.bench", "speed of the closed loop, side by side"),
    ("sweep", "isp_codegen.commands.sweep",
     "many runs (Monte Carlo and grids over config keys) on every core or a Dask cluster"),
    ("verify", "isp_codegen.commands.verify",
     "check the simplifying assumptions numerically (exit 1 when one fails)"),
    ("embed", "isp_codegen.commands.embed",
     "write a controller's standalone C99 (isp_<ctrl>.h/.c) for a gimbal into a folder"),
    ("sample-rate", "isp_codegen.commands.sample_rate",
     "slowest sample rate at which each embedded controller holds the line of sight (bisection)"),
    ("analyze", "isp_codegen.commands.analyze",
     "poles, stable step, margins and equivalent gains of the linearized loop"),
    ("isolation", "isp_codegen.commands.isolation",
     "camera rate over base rate against frequency (sine sweeps, linear model)"),
    ("tune", "isp_codegen.commands.tune", "tune a controller's gains on a motion (scipy.optimize)"),
    ("sensitivity", "isp_codegen.commands.sensitivity",
     "the afsmc-vs-pid comparison for other initial f0 and sigma0"),
    ("experiment", "isp_codegen.commands.experiment",
     "an excitation plan (CSV) to play on a rig for isp identify"),
    ("identify", "isp_codegen.commands.identify",
     "fit a gimbal's inertias, friction and torque delay to a bench log"),
)
#: Sub-command modules, in the order `isp --help` lists them.
COMMAND_MODULES = tuple(module for _, module, _ in COMMANDS)


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit status 2, and a negative
    number in scientific notation (``--step -1e-4``) is a value, not a flag."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-inf$")

    def error(self, message: str):
        sys.stderr.write(f"isp: error: {message}\n")
        raise SystemExit(2)


def build_parser(commands: tuple[str, ...] | None = None) -> argparse.ArgumentParser:
    """The `isp` parser: the sub-commands named in ``commands`` (None: every one) built by
    their modules, each other one listed by its name and help line only, its module not
    imported (what `isp --help` shows needs no more)."""
    parser = _Parser(prog="isp", description="Inertially stabilized platform toolchain.")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, module_name, help_line in COMMANDS:
        if commands is None or name in commands:
            importlib.import_module(module_name).add_parser(subparsers)
        else:
            subparsers.add_parser(name, help=help_line)
    return parser


def _command_named(argv: list[str]) -> tuple[str, ...]:
    """The sub-command ``argv`` runs, as ``build_parser`` takes it: () when it names none
    (`isp --help`, a typo): every command is then listed, none imported."""
    names = {name for name, _, _ in COMMANDS}
    return (argv[0],) if argv and argv[0] in names else ()


#: Settings (config keys) that a flag of the same command can set, and the flag.
SETTING_FLAGS = {
    "simulation.step": "step",
    "simulation.duration": "duration",
    "simulation.log_every": "log_every",
    "simulation.log_rate": "log_rate",
    "simulation.plant": "plant",
    "simulation.controller_rate": "controller_rate",
    "metrics.skip": "skip",
    "controller": "controller",
}


def setting_message(exc: UserError, args: argparse.Namespace) -> str:
    """The error in the user's words: the flag when a flag set the value, else the key
    (in the config file they gave, or the default)."""
    key = getattr(exc, "key", None)
    if key is None:
        return str(exc)
    flag = SETTING_FLAGS.get(key)
    if flag is not None and getattr(args, flag, None) is not None:
        return f"--{flag.replace('_', '-')} {exc.problem}"
    config = getattr(args, "config", None)
    return f"{config}: {exc}" if config is not None else f"{exc} (the default)"


def _describe(exc: BaseException) -> str:
    """One line for an error no specific check caught, naming what was being handled
    (:func:`errors.handling`) when the error itself names no file."""
    what = handled(exc)
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    if isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror
    elif isinstance(exc, MemoryError):
        text = ("out of memory: the run asked for more than this machine has (a shorter run, "
                "a coarser log or fewer harmonics?)")
    elif isinstance(exc, OverflowError):
        text = f"a number out of range: {exc} (a setting too large for a double?)"
    elif isinstance(exc, RecursionError):
        text = "input nested too deeply to read"
    elif isinstance(exc, ArithmeticError):
        text = f"a number out of range: {exc} (a setting too small or too large for a double?)"
    elif type(exc).__name__ == "LinAlgError":
        text = (f"a matrix of the model has non-finite entries ({exc}): a setting too large "
                f"for a double?")
    else:
        text = str(exc) or type(exc).__name__
    return text if what is None else f"{what}: {text}"


class _Terminated(BaseException):
    """SIGTERM or SIGHUP (a closed terminal), raised as an exception so that every partial
    output is cleaned up; ``signum`` is the signal's number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _raise_terminated(signum, frame):
    raise _Terminated(signum)


#: The signals that end a run as SIGTERM does: cleaned up, exit status 128 + the signal.
TERMINATING_SIGNALS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP")
                            if hasattr(signal, name))


def main(argv: list[str] | None = None) -> int:
    """Run one command. Warnings are held until it ends: one ``isp: warning:`` line
    each when it completes; dropped when it stops on bad input, whose one error line
    says what matters (a NumPy overflow warning is a symptom of the bad value)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    # Only the module of the command that runs is imported, and it imports what it
    # needs when it runs: `isp --help` starts at once.
    parser = build_parser(_command_named(argv))
    args = parser.parse_args(argv)
    previous = {signum: signal.signal(signum, _raise_terminated)
                for signum in TERMINATING_SIGNALS}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            status = int(args.run(args) or 0)
        except UserError as exc:
            sys.stderr.write(f"isp: error: {setting_message(exc, args)}\n")
            return 2
        except (OSError, UnicodeError, ArithmeticError, MemoryError, RecursionError) as exc:
            # The last line of defence: what the operating system, a decoder or the
            # floating-point range refused is the user's input or environment, and
            # gets one line, never a traceback (the specific checks say more).
            sys.stderr.write(f"isp: error: {_describe(exc)}\n")
            return 2
        except ValueError as exc:
            if type(exc).__name__ != "LinAlgError":  # numpy's, without importing numpy here
                raise
            sys.stderr.write(f"isp: error: {_describe(exc)}\n")
            return 2
        except KeyboardInterrupt:
            sys.stderr.write("isp: interrupted\n")
            return 130
        except _Terminated as exc:
            hung_up = exc.signum == getattr(signal, "SIGHUP", None)
            sys.stderr.write("isp: hung up\n" if hung_up else "isp: terminated\n")
            return 128 + exc.signum
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)
    for message in dict.fromkeys(str(w.message).splitlines()[0] for w in caught):
        sys.stderr.write(f"isp: warning: {message}\n")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
