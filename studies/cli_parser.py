"""The command line's argument parser: every command and its options (:func:`parser`).

The commands themselves are :mod:`studies.cli`'s; this module only describes them.
"""

from __future__ import annotations

import argparse


def parser(commands, description):
    """The ``servoreduce`` argument parser: ``commands`` maps each command's name to its function,
    ``description`` is the help's text (:mod:`studies.cli`'s docstring)."""
    p = argparse.ArgumentParser(
        prog="servoreduce", description=description, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = p.add_subparsers(dest="command", required=True)
    _run_parser(sub, commands)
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
    rp.set_defaults(func=commands["report"])
    _compare_parser(sub, commands)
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
    b.set_defaults(func=commands["bound"])
    v = sub.add_parser("validate", help="validate a spec and print its run matrix")
    v.add_argument("spec")
    v.add_argument("--rows", type=int, default=10, help="rows of the run matrix to print")
    v.add_argument("--plugin", action="append", default=[], metavar="PATH", help="load strategies from a .py file")
    _spec_options(v)
    v.set_defaults(func=commands["validate"])
    s = sub.add_parser("strategies", help="list reduction strategies")
    s.add_argument("--plugin", action="append", default=[], metavar="PATH", help="load strategies from a .py file")
    s.set_defaults(func=commands["strategies"])
    y = sub.add_parser("systems", help="list systems")
    y.set_defaults(func=commands["systems"])
    return p


def _compare_parser(sub, commands):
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
    c.set_defaults(func=commands["compare"])


def _run_parser(sub, commands):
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
    r.set_defaults(func=commands["run"])


def _version():
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("servoreduce")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "unknown (not installed)"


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
