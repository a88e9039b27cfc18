"""The parser and the entry point: every error becomes one line and an exit code, never a traceback."""
from __future__ import annotations

import argparse
import os
import sys

import shtab

from .. import __version__
from ..core.fileio import UnsafeOutput
from ..errors import DemcalError, StudyInvalid, printable
from .calibration_commands import cmd_calibrate, cmd_uncertainty
from .common import EXIT_INVALID, EXIT_OK, EXIT_RUN_FAILED
from .diagnosis_commands import cmd_add_effect, cmd_compare, cmd_diagnose, cmd_ladder, cmd_report
from .doe_commands import cmd_doe_analyze, cmd_doe_design
from .runs_commands import cmd_batch, cmd_runs, cmd_show
from .study_commands import cmd_effects, cmd_geometries, cmd_init, cmd_render, cmd_run, cmd_validate

RUNNING_COMMANDS = ("batch", "calibrate", "compare", "diagnose", "ladder", "uncertainty", "report")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="demcal", description="demcal: calibrate DEM models against laboratory tests, driving LIGGGHTS and YADE headless")
    parser.add_argument("--version", action="version", version=f"demcal {__version__}")
    parser.add_argument("--allow-large", action="store_true",
                        help="run specimens estimated to need more than half of this machine's memory")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in (_study_commands, _calibration_commands, _diagnosis_commands, _runs_commands, _doe_commands):
        group(sub)
    p = sub.add_parser("completion", help="print a shell completion script (bash, zsh or tcsh)",
                       description="Print a completion script for the shell, e.g. in ~/.bashrc: "
                                   'eval "$(demcal completion bash)"')
    p.add_argument("shell", choices=("bash", "zsh", "tcsh"))
    p.set_defaults(func=lambda args: _completion(args.shell))
    for name, help_, func in (("geometries", "list test geometries with conditions and responses", cmd_geometries),
                              ("effects", "list contact laws and physical effects with parameters", cmd_effects)):
        p = sub.add_parser(name, help=help_, description=help_)
        p.add_argument("--json", action="store_true", help="print the list as JSON")
        p.set_defaults(func=func)
    return parser


def _completion(shell: str) -> int:
    # generated from this parser, so it cannot fall behind the commands
    print(shtab.complete(build_parser(), shell=shell))
    return EXIT_OK


def study_command(sub, name: str, help_: str, func) -> argparse.ArgumentParser:
    """A command on one study: STUDY, and the executor options for the commands that run solvers."""
    p = sub.add_parser(name, help=help_, description=help_)
    p.add_argument("study", metavar="STUDY", help="study folder (holding study.toml) or the study.toml file"
                   ).complete = shtab.FILE  # a folder or a file: the shell completes both
    p.set_defaults(func=func)
    if name in RUNNING_COMMANDS:
        p.add_argument("--executor", choices=("local", "dask"), default="local",
                       help="where solver runs execute: this machine (default) or a Dask cluster")
        p.add_argument("--scheduler", metavar="ADDRESS",
                       help="Dask scheduler, e.g. tcp://10.0.0.5:8786 (default with --executor dask: a "
                            "LocalCluster on 127.0.0.1, one single-threaded worker per --workers)")
        p.add_argument("--verbose", action="store_true", help="one line per completed run on stderr")
    return p


def _study_commands(sub) -> None:
    p = sub.add_parser("init", help="write a commented, valid study to fill in",
                       description="Write a commented, valid study.toml into DIR for one geometry and solver.")
    p.add_argument("dir", metavar="DIR", nargs="?")
    p.add_argument("--geometry", help="see --list")
    p.add_argument("--solver", help="liggghts or yade (default: the only one that runs the geometry)")
    p.add_argument("--list", action="store_true", help="list the geometries and the solvers that run them")
    p.set_defaults(func=cmd_init)

    p = study_command(sub, "validate", "check a study file; report every problem with its field", cmd_validate)
    p.add_argument("--json", action="store_true", help="print the result (or the problems) as one JSON object")
    for name, help_, func in (("render", "write the deck/script of one test for reading or editing", cmd_render),
                              ("run", "run one test (or reuse its cached run) and print the responses", cmd_run)):
        p = study_command(sub, name, help_, func)
        p.add_argument("--test", required=True, help="test name from the study")
        p.add_argument("--set", action="append", metavar="NAME=VALUE", default=[],
                       help="override a parameter (repeatable)")
        p.add_argument("--seed", type=int, default=1, help="replicate seed (default 1)")
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        if name == "render":
            p.add_argument("--out", help="output folder (default STUDY/rendered/TEST)")
        else:
            p.add_argument("--timeout", type=float, help="seconds before the solver is killed (default: the test's)")


def _calibration_commands(sub) -> None:
    p = study_command(sub, "calibrate", "calibrate the study ([calibration] method: doe chain, least_squares, optuna "
                      "or surrogate)", cmd_calibrate)
    p.add_argument("--stage", choices=("screen", "ascent", "rsm", "verify"), default="verify",
                   help="stop after this stage (default: verify, the whole chain)")
    p.add_argument("--workers", type=int, help="solver runs at once (default: one per core)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _diagnosis_commands(sub) -> None:
    for name, help_, func in (
            ("compare", "the calibrated model on every test: measured vs simulated, z-scores, where it fails",
             cmd_compare),
            ("diagnose", "rank the effects missing from the model by how much of the misfit each would explain",
             cmd_diagnose),
            ("ladder", "every model version with its errors, AIC/BIC and solver runs", cmd_ladder),
            ("uncertainty", "std and correlation of the calibrated parameters; flags those the data cannot identify",
             cmd_uncertainty)):
        p = study_command(sub, name, help_, func)
        p.add_argument("--replicates", type=int, default=3, help="seeds per test (default 3; at least 2)")
        p.add_argument("--workers", type=int, help="solver runs at once (default: one per core)")
        p.add_argument("--json", action="store_true", help="print the result as one JSON object")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        if name == "diagnose":
            p.add_argument("--candidates", help="comma-separated effects to try (default: every effect the "
                                                "study's tests can run)")
    p = study_command(sub, "report", "write a self-contained HTML report (figures, tables, 3-D renders, VTK) of "
                                "whatever the study has done", cmd_report)
    p.add_argument("--no-runs", action="store_true",
                   help="only what is on disk: no comparison runs (a version without one is shown without curves)")
    p.add_argument("--workers", type=int, help="solver runs at once (default: one per core)")
    p.add_argument("--json", action="store_true", help="print the written files as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p = study_command(sub, "add-effect", "switch an effect on as a new model version (the previous one is kept)",
                      cmd_add_effect)
    p.add_argument("effect", metavar="EFFECT", help="see `demcal effects`")
    p.add_argument("--range", action="append", metavar="[NAME=]LOW,HIGH",
                   help="calibration range of the effect's parameter (repeatable; default: the registry's)")


def _runs_commands(sub) -> None:
    p = study_command(sub, "runs", "list the study's stored runs (key, test, state, seed, wall time, parameters)",
                      cmd_runs)
    p.add_argument("--test", help="only the runs of this test")
    p.add_argument("--where", action="append", metavar="NAME=VALUE", default=[],
                   help="only runs with this parameter value (repeatable)")
    p.add_argument("--failed", action="store_true", help="only runs that failed, are unfinished or damaged")
    p.add_argument("--json", action="store_true", help="print the rows as one JSON list")
    p = study_command(sub, "show", "one stored run: its spec, responses and files", cmd_show)
    p.add_argument("key", metavar="KEY", help="a run key (see `demcal runs`)")
    p.add_argument("--json", action="store_true", help="print the run as one JSON object")

    p = study_command(sub, "batch", "run every row of a parameter table on the study's tests; write a results table",
                      cmd_batch)
    p.add_argument("--table", required=True, metavar="POINTS.csv", help="header: parameter names; one point per row")
    p.add_argument("--test", action="append", help="test name (repeatable; default: every test)")
    p.add_argument("--replicates", type=int, default=1, help="seeds 1..K per point and test")
    p.add_argument("--workers", type=int, help="solver runs at once (default: one per core)")
    p.add_argument("--out", help="results CSV (default STUDY/batch/<table>-results.csv)")
    p.add_argument("--json", action="store_true", help="print the counts, the files written and every row as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _doe_commands(sub) -> None:
    doe = sub.add_parser("doe", help="designs and ANOVA on tables made elsewhere").add_subparsers(
        dest="doe_command", required=True, metavar="DOE_COMMAND")
    p = doe.add_parser("design", help="write a design table (coded and actual columns)")
    p.add_argument("kind", choices=("plackett_burman", "full_factorial", "fractional_factorial", "box_behnken",
                                    "central_composite", "latin_hypercube", "sobol"))
    p.add_argument("--factors", required=True, help="name:low:high[:log],... (log: coded in log10)")
    p.add_argument("--runs", type=int, help="runs (Plackett-Burman: a multiple of 4; LHS/Sobol: sample size)")
    p.add_argument("--centre", type=int, help="centre points")
    p.add_argument("--generators", help="fractional factorial generators, e.g. 'a b c ab'")
    p.add_argument("--face", default="face_centred", choices=("face_centred", "inscribed", "circumscribed"))
    p.add_argument("--alpha", default="rotatable", choices=("rotatable", "orthogonal"))
    p.add_argument("--seed", type=int, help="randomise the run order with this seed (LHS/Sobol: the sample seed)")
    p.add_argument("--out", help="CSV file (default: stdout)")
    p.add_argument("--json", action="store_true", help="print the design (rows, notes) as one JSON object")
    p.set_defaults(func=cmd_doe_design)
    p = doe.add_parser("analyze", help="regression + ANOVA of a design table")
    p.add_argument("table", metavar="TABLE.csv")
    p.add_argument("--response", required=True)
    p.add_argument("--factors", help="comma-separated factor columns (default: every varying numeric column)")
    p.add_argument("--model", default="linear", help='linear, interaction, quadratic, or terms "A + B + A*B + A^2"')
    p.add_argument("--coded", action="store_true", help="factor columns are already coded -1..+1")
    p.add_argument("--low", help="comma-separated low levels (default: column minima)")
    p.add_argument("--high", help="comma-separated high levels (default: column maxima)")
    p.add_argument("--reduce", type=float, metavar="ALPHA", help="backward elimination at this alpha (hierarchical)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_doe_analyze)


def _terminate(signum, frame):  # SIGTERM (a kill, a batch system) behaves like Ctrl-C
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    import signal

    from ..runs import batch, executors
    from ..runs.batch import TooManyFailures
    args = build_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    if args.allow_large:  # through the environment, so that worker processes see it too
        from ..study import ALLOW_LARGE
        os.environ[ALLOW_LARGE] = "1"
    try:
        if getattr(args, "executor", None):
            executors.choose("dask" if args.scheduler else args.executor, args.scheduler)
            batch.VERBOSE["on"] = args.verbose
        return args.func(args)
    except TooManyFailures as exc:
        print(f"stopped: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except StudyInvalid as exc:
        for problem in exc.problems:
            print(f"error: {problem}", file=sys.stderr)
        print(f"{len(exc.problems)} problem(s); nothing was run.", file=sys.stderr)
        return EXIT_INVALID
    except DemcalError as exc:
        print(f"error: {printable(exc)}", file=sys.stderr)
        return EXIT_INVALID
    except BrokenPipeError:  # output piped into `head` and the like: not an error
        sys.stderr.close()
        return EXIT_OK
    except UnsafeOutput as exc:  # a link planted in the study, a file where a folder belongs: the input
        print(f"error: {printable(exc)}; nothing was written there", file=sys.stderr)
        return EXIT_INVALID
    except OSError as exc:  # a full disk, a folder without write permission: one line, not a traceback
        where = f" ({printable(exc.filename)})" if getattr(exc, "filename", None) else ""
        print(f"error: {printable(exc.strerror or exc)}{where}; completed runs are kept", file=sys.stderr)
        return EXIT_RUN_FAILED
    except Exception as exc:  # a defect of demcal: one line, the traceback only when asked for
        if os.environ.get("DEMCAL_DEBUG"):
            raise
        print(f"error: internal error ({exc.__class__.__name__}: {printable(exc)}); completed runs are "
              "kept; DEMCAL_DEBUG=1 shows the traceback", file=sys.stderr)
        return EXIT_RUN_FAILED
    except KeyboardInterrupt:
        from ..runs.runner import kill_all_running
        stopped = kill_all_running()
        print(f"interrupted: {stopped} running solver(s) stopped; completed runs are kept and the next call "
              "runs the rest", file=sys.stderr)
        return 130
    finally:
        executors.CHOICE.close()
