"""The ``servoreduce`` command line.

Exit codes: 0 success; 1 a run failed (results are still written);
2 bad input (malformed spec or argument; nothing runs).
"""

from __future__ import annotations

import argparse
import sys

from reduction.errors import ServoreduceError


def _cmd_run(args):
    from .study import run_study

    out, runs = run_study(args.spec, args.out, resume=args.resume, log=(lambda *a: None) if args.quiet else print)
    failed = runs[runs["status"] != "ok"]
    print(f"{len(runs)} runs, {len(failed)} failed -> {out}")
    return 1 if len(failed) else 0


def _cmd_validate(args):
    import pandas as pd

    from .runner import flat_parameters, run_id
    from .spec import load_spec

    spec, scenarios = load_spec(args.spec)
    rows = [{"run_id": run_id(s), **flat_parameters(s)} for s in scenarios]
    frame = pd.DataFrame(rows)
    print(f"{spec.name}: {len(frame)} runs")
    varying = [c for c in frame.columns if frame[c].astype(str).nunique() > 1 or c in ("run_id", "label")]
    print(frame[varying].head(args.rows).to_string(index=False))
    return 0


def _cmd_systems(args):
    from dynamics.systems import SYSTEMS

    for name, entry in SYSTEMS.items():
        params = ", ".join(f"{k}={v}" for k, v in entry.defaults.items())
        print(f"{name}: {entry.description}\n    parameters: {params}\n    tracked point: {entry.tracked_point}")
    return 0


def _cmd_strategies(args):
    from reduction.registry import registered

    for name, (cls, origin) in registered().items():
        params = ", ".join(f"{k}={v!r}" for k, v in cls.parameters.items()) or "-"
        print(f"{name:<12} {origin:<10} parameters: {params}")
    return 0


def parser():
    p = argparse.ArgumentParser(prog="servoreduce", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a study spec and write its results")
    r.add_argument("spec", help="study spec (TOML)")
    r.add_argument("--out", help="results folder (default results/<study>)")
    r.add_argument("--resume", action="store_true", help="skip runs already stored with the same id")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.set_defaults(func=_cmd_run)
    v = sub.add_parser("validate", help="validate a spec and print its run matrix")
    v.add_argument("spec")
    v.add_argument("--rows", type=int, default=10, help="rows of the run matrix to print")
    v.set_defaults(func=_cmd_validate)
    s = sub.add_parser("strategies", help="list reduction strategies")
    s.set_defaults(func=_cmd_strategies)
    y = sub.add_parser("systems", help="list systems")
    y.set_defaults(func=_cmd_systems)
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except ServoreduceError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
