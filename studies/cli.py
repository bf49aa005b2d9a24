"""The ``servoreduce`` command line.

Exit codes: 0 success; 1 a run failed (results are still written);
2 bad input (malformed spec or argument, a folder that cannot be written or
read; nothing runs); 130 interrupted (Ctrl-C; every finished run is kept).
Errors are one line; ``--debug`` adds the traceback.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import traceback

from .executors import single_thread_env

single_thread_env()  # before numpy loads: one BLAS thread per process

from reduction.errors import ServoreduceError, SpecError  # noqa: E402

from .cli_parser import parser  # noqa: E402
from .limits import interrupted, mark_interrupted  # noqa: E402


def _logging(level):
    """Messages of the ``studies`` loggers at ``level`` and above on stdout, one line each, as plain text.

    While a progress bar runs, :func:`main` routes them above it
    (``tqdm.contrib.logging``), so neither garbles the other.
    """
    logger = logging.getLogger("studies")
    logger.setLevel(level)
    if not any(isinstance(h, _Stdout) for h in logger.handlers):
        handler = _Stdout()
        handler.setFormatter(logging.Formatter("%(message)s"))
        logger.addHandler(handler)
        logger.propagate = False


class _Stdout(logging.StreamHandler):
    """A handler on whatever ``sys.stdout`` is when a message comes (a test's capture, a notebook's)."""

    @property
    def stream(self):
        return sys.stdout

    @stream.setter
    def stream(self, value):  # StreamHandler.__init__ sets it; the property always answers sys.stdout
        pass


def _overrides(args):
    """The ``--set`` items, ``--repeat N`` last as ``repeat=N``."""
    if args.repeat is not None and args.repeat < 1:
        raise SpecError(f"--repeat: expected a number of repetitions >= 1, got {args.repeat}")
    extra = [f"repeat={args.repeat}"] if args.repeat is not None else []
    if getattr(args, "engine", None) is not None:
        extra.append(f"engine={args.engine}")
    return [*args.set, *extra]


def _cmd_run(args):
    from .executors import make_executor
    from .study import run_study

    if args.jobs is not None and args.jobs < 1:
        raise SpecError(f"-j: expected a number of workers >= 1, got {args.jobs}")
    if args.timeout is not None and not args.timeout > 0:
        raise SpecError(f"--timeout: expected seconds > 0 (inf: none), got {args.timeout}")
    if args.retry_failed and not args.resume:
        raise SpecError("--retry-failed: only with --resume (it reruns the stored runs that failed)")
    resources = None
    if args.cluster:
        if args.scheduler:
            raise SpecError(
                "--cluster, --scheduler: one or the other (a cluster of batch jobs starts its own scheduler)"
            )
        from .spec import load_spec

        resources = load_spec(args.spec, _overrides(args))[0].cluster  # [cluster]: the jobs' resources
    out, runs = run_study(
        args.spec,
        args.out,
        resume=args.resume,
        plugins=args.plugin,
        executor=make_executor(args.executor, args.jobs, args.scheduler, cluster=args.cluster, resources=resources),
        progress=not args.quiet,
        overrides=_overrides(args),
        filters=args.filter,
        timeout=args.timeout,
        retry_failed=args.retry_failed,
    )
    failed = runs[runs["status"] != "ok"]
    print(f"{len(runs)} runs, {len(failed)} failed -> {out}")
    return 1 if len(failed) else 0


def _cmd_report(args):
    from pathlib import Path

    from .report import build_report
    from .storage import RUNS

    root = Path(args.dir)
    if not (root / RUNS).is_file():
        raise SpecError(f"{root}: no {RUNS} here; expected a results folder written by 'servoreduce run'")
    if args.filter:
        from .filters import filter_folder

        if not args.out:
            raise SpecError("--filter: give --out DIR for the report of the subset (the study's own stays as it is)")
        root = filter_folder(root, args.out, args.filter)
    elif args.out:  # the report of a copy: the source folder is not written
        from .filters import copy_folder

        root = copy_folder(root, args.out)
    paths = build_report(root, score=args.score)
    print(f"{paths['html']}\n{paths['md']} ({len(paths['figures'])} figures in {root / 'figures'})")
    return 0


def _cmd_compare(args):
    from .compare import build_compare

    paths = build_compare(args.dirs, args.out, filters=args.filter, score=args.score)
    print(f"{paths['html']}\n{paths['md']}\n{paths['explorer']} ({len(paths['comparison'].runs)} runs)")
    return 0


def _cmd_bound(args):
    from .bound import compute_bound
    from .executors import make_executor

    if args.jobs < 1:
        raise SpecError(f"-j: expected a number of workers >= 1, got {args.jobs}")
    if (args.max_iter is not None and args.max_iter < 0) or (args.tol is not None and not args.tol >= 0):
        raise SpecError(f"--max-iter, --tol: expected numbers >= 0, got {args.max_iter}, {args.tol}")
    from .storage import folder_lock

    executor = make_executor("local", args.jobs)
    try:
        with folder_lock(args.dir, create=False):  # bound.parquet: not while a run writes the folder
            table = compute_bound(
                args.dir, max_iter=args.max_iter, tol=args.tol, backend=args.backend, executor=executor
            )
    finally:
        executor.close()
    missing = int((table["ise_bound"].isna() & (table["status"] != "unlimited")).sum()) if len(table) else 0
    print(f"{len(table)} grid points, {missing} without a bound -> {args.dir}/bound.parquet")
    return 1 if missing else 0


def _cmd_validate(args):
    # builds and checks the runs without pandas, SciPy or numba (docs/cli.md: what validate imports)
    from .checks import check_runs
    from .filters import select
    from .runner import flat_parameters, run_engine, run_id
    from .spec import check_strategies, load_spec
    from .table import run_matrix, varying_columns

    spec, every = load_spec(args.spec, _overrides(args))
    scenarios = select(every, args.filter)
    check_strategies(scenarios, [*spec.plugins, *args.plugin], spec.override_builtins)
    check_runs(spec, scenarios, every)
    # the engine each run will take (a column where it varies: e.g. qp's backends other than active-set)
    rows = [
        {"run_id": run_id(s, spec.engine), **flat_parameters(s), "engine": run_engine(s, spec.engine)}
        for s in scenarios
    ]
    print(f"{spec.name}: {len(rows)} runs")
    print(run_matrix(rows, varying_columns(rows), args.rows))
    return 0


def _cmd_systems(args):
    from dynamics.systems import SYSTEMS

    for name, entry in SYSTEMS.items():
        params = ", ".join(f"{k}={v:.4g}" for k, v in entry.defaults.items())
        model = entry.build()
        print(f"{name}: {entry.description}\n    parameters: {params}\n    inputs: {', '.join(model.input_names)}")
    return 0


def _cmd_strategies(args):
    from reduction.registry import load_plugin, registered, unavailable

    for p in args.plugin:
        load_plugin(p)
    for name, (cls, origin) in registered().items():
        params = ", ".join(f"{k}={v!r}" for k, v in cls.parameters.items()) or "-"
        choices = "".join(f"; {k} in {list(v)}" for k, v in cls.choices.items())
        print(f"{name:<12} parameters: {params}{choices}  [{origin}]")
    for name, reason in unavailable().items():
        print(f"{name:<12} UNAVAILABLE: {reason}")
    return 0


#: Each command's function, by the name the parser gives it.
COMMANDS = {
    "run": _cmd_run,
    "report": _cmd_report,
    "compare": _cmd_compare,
    "bound": _cmd_bound,
    "validate": _cmd_validate,
    "strategies": _cmd_strategies,
    "systems": _cmd_systems,
}


def main(argv=None):
    args = parser(COMMANDS, __doc__).parse_args(argv)
    previous = signal.signal(signal.SIGINT, _interrupt)
    _logging(_level(args))  # before the redirection below, which takes this handler over
    try:
        with _above_the_bar(args):
            return args.func(args)
    except KeyboardInterrupt as exc:
        signal.signal(signal.SIGINT, _at_once)  # a second Ctrl-C ends at once
        hint = getattr(exc, "hint", "rerun the same command with --resume to finish")
        where = f"{exc}; {hint}" if str(exc) else "nothing was changed"
        print(f"interrupted: {where}", file=sys.stderr)
        return 130
    except (ServoreduceError, OSError, UnicodeDecodeError) as exc:
        if args.debug:
            traceback.print_exc()
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        if args.debug:
            raise
        print(f"error: {type(exc).__name__}: {_one_line(exc)} (a bug? rerun with --debug for the traceback)",
              file=sys.stderr)  # fmt: skip
        return 1
    finally:
        if not interrupted():  # after a Ctrl-C the process ends: a second one must still end it at once
            signal.signal(signal.SIGINT, previous)
        mark_interrupted(False)


def _above_the_bar(args):
    """Messages routed above the progress bar: only ``run`` shows one (tqdm.contrib.logging takes ~70 ms to import)."""
    if args.func is not _cmd_run:
        return contextlib.nullcontext()
    from tqdm.contrib.logging import logging_redirect_tqdm

    return logging_redirect_tqdm(loggers=[logging.getLogger("studies")])


def _level(args):
    """Which messages a command shows: ``run`` one line per run with ``--verbose``, ``bound`` unless ``--quiet``."""
    if args.func is _cmd_bound:
        return logging.WARNING if args.quiet else logging.INFO
    return logging.INFO if getattr(args, "verbose", False) else logging.WARNING


def _interrupt(signum, frame):
    """The first Ctrl-C: mark it as the user's, and stop where the command is (KeyboardInterrupt)."""
    mark_interrupted()
    signal.signal(signal.SIGINT, _at_once)
    raise KeyboardInterrupt


def _at_once(signum, frame):
    """A second Ctrl-C: end now, whatever is still being cleaned up."""
    os._exit(130)


def _one_line(exc):
    text = " ".join(str(exc).split())
    return text if len(text) < 600 else text[:600] + " ..."


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
