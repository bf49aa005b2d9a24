"""The ``servoreduce`` command line.

Exit codes: 0 success; 1 a run failed (results are still written);
2 bad input (malformed spec or argument, a folder that cannot be written or
read; nothing runs); 130 interrupted (Ctrl-C; every finished run is kept).
Errors are one line; ``--debug`` adds the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import sys
import traceback

from .executors import single_thread_env

single_thread_env()  # before numpy loads: one BLAS thread per process

from reduction.errors import ServoreduceError, SpecError  # noqa: E402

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


def _spec_options(p):
    """``--set``, ``--filter`` and ``--repeat``, shared by ``run`` and ``validate``."""
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="override a spec field by its dotted path, e.g. scenario.limits=0.03 or 'axes.product.limits=[0.02,0.04]'",
    )
    p.add_argument(
        "--filter",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="keep the runs whose parameter KEY (strategy, label, limits, ...) takes one of the values",
    )
    p.add_argument("--repeat", type=int, default=None, metavar="N", help="repeat noisy runs over N noise seeds")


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
    missing = int(table["ise_bound"].isna().sum()) if len(table) else 0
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


def parser():
    p = argparse.ArgumentParser(
        prog="servoreduce", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = p.add_subparsers(dest="command", required=True)
    _run_parser(sub)
    rp = sub.add_parser(
        "report",
        help="regenerate report.html, report.md and figures/ of a results folder from its stored files",
        description="Regenerate report.html (one self-contained page), report.md and figures/ of a results "
        "folder from runs.parquet, timeseries.parquet and manifest.json alone; nothing is rerun.",
    )
    rp.add_argument("dir", help="results folder (e.g. results/strategies)")
    rp.add_argument(
        "--filter", action="append", default=[], metavar="KEY=V1,V2", help="report only the matching runs (needs --out)"
    )
    rp.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="write the report (of the filtered runs) into DIR with a copy of the study files, not into the source",
    )
    rp.add_argument(
        "--score",
        default=None,
        choices=["worst_rms", "priority", "mean_rms", "weighted"],
        help="what ranks the comparison table, instead of the spec's [report] score (see docs/reports.md)",
    )
    rp.set_defaults(func=_cmd_report)
    _compare_parser(sub)
    b = sub.add_parser(
        "bound",
        help="the offline optimum per grid point of a results folder (bound.parquet)",
        description="For every grid point (runs differing only in the strategy) of a results folder, start the "
        "offline optimum from the best causal run's torques and write bound.parquet.",
    )
    b.add_argument("dir", help="results folder written by 'servoreduce run'")
    b.add_argument("--max-iter", type=int, default=None, help="most QPs per grid point (default: the spec's [bound])")
    b.add_argument("--tol", type=float, default=None, help="relative ISE improvement that ends the iteration")
    b.add_argument(
        "--backend",
        choices=["riccati", "clarabel", "osqp"],
        default=None,
        help="QP solver (default: the spec's [bound] backend, riccati)",
    )
    b.add_argument("-j", "--jobs", type=int, default=1, help="worker processes (default 1)")
    b.add_argument("--quiet", action="store_true", help="only the summary")
    b.set_defaults(func=_cmd_bound)
    v = sub.add_parser("validate", help="validate a spec and print its run matrix")
    v.add_argument("spec")
    v.add_argument("--rows", type=int, default=10, help="rows of the run matrix to print")
    v.add_argument("--plugin", action="append", default=[], metavar="PATH", help="load strategies from a .py file")
    _spec_options(v)
    v.set_defaults(func=_cmd_validate)
    s = sub.add_parser("strategies", help="list reduction strategies")
    s.add_argument("--plugin", action="append", default=[], metavar="PATH", help="load strategies from a .py file")
    s.set_defaults(func=_cmd_strategies)
    y = sub.add_parser("systems", help="list systems")
    y.set_defaults(func=_cmd_systems)
    return p


def _compare_parser(sub):
    """The ``compare`` command's options."""
    c = sub.add_parser(
        "compare",
        help="one report over several results folders: rankings, performance profiles, a table explorer",
        description="Rank the strategies of several results folders (studies) per study and overall, draw "
        "their performance profiles and write explorer.html with every run; the folders are only read.",
    )
    c.add_argument("dirs", nargs="+", metavar="DIR", help="results folders written by 'servoreduce run'")
    c.add_argument("--out", required=True, help="folder of compare.md, compare.html, explorer.html (not in a DIR)")
    c.add_argument("--filter", action="append", default=[], metavar="KEY=V1,V2", help="only the matching runs")
    c.add_argument("--score", default=None, choices=["worst_rms", "priority", "mean_rms", "weighted"],
                   help="the score of every study (default: each study's own [report] score)")  # fmt: skip
    c.set_defaults(func=_cmd_compare)


def _run_parser(sub):
    """The ``run`` command's options."""
    r = sub.add_parser("run", help="run a study spec and write its results")
    r.add_argument("spec", help="study spec (TOML)")
    r.add_argument("--out", help="results folder (default results/<study>)")
    r.add_argument("--resume", action="store_true", help="skip runs already stored with the same id")
    r.add_argument("--retry-failed", action="store_true", help="with --resume: rerun the stored runs that failed")
    r.add_argument(
        "--timeout", type=float, default=None, metavar="SECONDS", help="time limit of one run (default [resources])"
    )
    r.add_argument(
        "--engine",
        choices=["auto", "compiled", "python"],
        default=None,
        help="closed loop: compiled where it applies (auto, the spec's default), compiled, or the Python reference",
    )
    chatter = r.add_mutually_exclusive_group()
    chatter.add_argument("--quiet", action="store_true", help="no progress bar or output but the summary")
    chatter.add_argument("--verbose", action="store_true", help="one line per finished run")
    r.add_argument("-j", "--jobs", type=int, default=None, help="worker processes (default: all cores; 1 = serial)")
    r.add_argument("--executor", choices=["local", "dask"], default="local", help="local process pool or Dask")
    r.add_argument("--scheduler", default=None, metavar="ADDR", help="address of a running Dask scheduler")
    r.add_argument(
        "--cluster",
        choices=["slurm", "pbs"],
        default=None,
        help="Dask on -j batch jobs of Slurm or PBS (dask-jobqueue; the jobs' resources in the spec's [cluster])",
    )
    r.add_argument("--plugin", action="append", default=[], metavar="PATH", help="load strategies from a .py file")
    _spec_options(r)
    r.set_defaults(func=_cmd_run)


def _version():
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("servoreduce")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "unknown (not installed)"


def main(argv=None):
    args = parser().parse_args(argv)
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
