"""Run a study: expand the spec, execute the runs, persist, write the report."""

from __future__ import annotations

import datetime as _dt
import hashlib
import logging
import math
import platform
import subprocess
import sys
import time
from functools import partial
from importlib import metadata
from pathlib import Path

from tqdm import tqdm

from .checks import check_runs
from .executors import SerialExecutor
from .filters import select
from .limits import kernels_cached
from .report import build_report
from .runner import execute, failed_run, run_ids, run_name, strategy_defaults
from .spec import check_strategies, load_spec
from .storage import STRATEGY_DEFAULTS, ResultStore, folder_lock

logger = logging.getLogger(__name__)

#: Said once when the kernels are not in numba's cache yet.
COMPILING = "compiling the numeric kernels, once per install (about a minute; later start-ups load them from the cache)"

PACKAGES = (
    "numpy",
    "scipy",
    "numba",
    "pandas",
    "pyarrow",
    "matplotlib",
    "cvxpy",
    "osqp",
    "clarabel",
    "daqp",
    "pydantic",
    "dask",
)


def provenance():
    """Versions of Python and the numeric packages, and the git state."""
    versions = {"python": platform.python_version()}
    for pkg in PACKAGES:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    git = {"commit": None, "dirty": None}
    root = Path(__file__).resolve().parent.parent
    try:
        git["commit"] = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        git["dirty"] = bool(
            subprocess.run(
                ["git", "status", "--porcelain", "--", ".", ":!results"], cwd=root, capture_output=True, text=True
            ).stdout.strip()
        )
    except (OSError, subprocess.CalledProcessError):
        pass
    return {"versions": versions, "git": git, "platform": platform.platform()}


def jsonable(value):
    """``value`` with non-finite floats spelled as TOML spells them (``"inf"``, ``"-inf"``, ``"nan"``).

    JSON has no infinity; pydantic's JSON mode would write ``null`` and lose
    e.g. ``limits = inf``.
    """
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


def run_study(
    spec_path,
    out=None,
    resume=False,
    log=None,
    plugins=(),
    executor=None,
    progress=False,
    overrides=(),
    filters=(),
    timeout=None,
    retry_failed=False,
):
    """Run every run of a spec and write the results folder, report included.

    Parameters
    ----------
    spec_path : path-like
    out : path-like or None
        Results folder; ``results/<study>`` by default.
    resume : bool
        Skip runs already stored with the same id.  With ``overrides`` or
        ``filters`` every stored run is kept (those outside the selection
        too); without, the spec is the study and the stored runs it no
        longer has are dropped.
    log : callable or None
        Receives one line per finished run; ``logging`` (logger
        ``studies.study``, level INFO) if None.
    plugins : sequence of path-like
        Strategy files besides the spec's ``plugins``.
    executor : executor or None
        From :func:`studies.executors.make_executor`; serial if None.
    progress : bool
        Show a progress bar (done / failed / skipped, time left).
    overrides, filters : sequence of str
        ``--set PATH=VALUE`` and ``--filter KEY=V1,V2`` items
        (:mod:`studies.overrides`); both are recorded in the manifest.
    timeout : float or None
        Per-run time limit (s) instead of the spec's ``[resources] timeout``.
    retry_failed : bool
        With ``resume``: also rerun the stored runs whose status is not ``ok``.

    Returns
    -------
    out : Path
        The results folder.
    runs : pandas.DataFrame
        ``runs.parquet`` after the study.
    """
    clock = time.perf_counter()
    log = log or logger.info
    spec, every = load_spec(spec_path, overrides)
    scenarios = select(every, filters)
    plugins = [*spec.plugins, *plugins]
    check_strategies(scenarios, plugins, spec.override_builtins)
    check_runs(spec, scenarios, every)
    out = Path(out) if out else Path("results") / spec.name
    executor = executor or SerialExecutor()
    origin = {**provenance(), "overrides": list(overrides), "filters": list(filters), "plugins": _plugin_files(plugins)}
    timeout = spec.resources.timeout if timeout is None else timeout
    if hasattr(executor, "timeout"):
        executor.timeout = timeout  # the local pool's last resort: kill a worker whose run ignores its limit
    try:
        with folder_lock(out):  # one writer per folder, from before the stored runs are read
            store = ResultStore(out, batch=True)  # the runs that finish within five seconds: one file
            started = _dt.datetime.now(_dt.UTC).isoformat()
            ids = run_ids(scenarios, spec.engine)
            todo = _todo(scenarios, ids, store.finished_ids(ok_only=retry_failed) if resume else set(), log)
            timings = {"expand": time.perf_counter() - clock}
            clock = time.perf_counter()
            fn = partial(
                execute,
                storage=spec.storage,
                plugins=plugins,
                timeout=timeout,
                override=tuple(spec.override_builtins),
                engine=spec.engine,
            )
            try:
                _execute_all(executor, fn, todo, store, progress, log, len(scenarios) - len(todo), spec.engine)
            except KeyboardInterrupt:
                executor.close()  # no worker goes on computing
                store.consolidate()  # the finished runs in the study's files: `report` and `--resume` read them
                _write_manifest(store, spec, spec_path, scenarios, origin, started, timings, interrupted=True)
                raise StudyInterrupted(out, len(store.finished_ids())) from None
            timings["runs"] = time.perf_counter() - clock
            # --resume with --set/--filter (a selection of the command) never deletes a stored run; the spec
            # alone is the study: its rerun drops the runs the spec no longer has
            keep = None if resume and (overrides or filters) else set(ids)
            _finish(
                out, store, spec, spec_path, scenarios, ids, keep, origin, started, timings, log, executor, progress
            )
            return out, store.runs()
    finally:
        executor.close()


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during a study: ``out`` holds ``stored`` finished runs (``--resume`` goes on)."""

    def __init__(self, out, stored):
        super().__init__(f"{stored} runs are stored in {out}")
        self.out, self.stored = out, stored


def _write_manifest(store, spec, spec_path, scenarios, origin, started, timings, interrupted=False):
    """``manifest.json``: spec, strategy defaults, command, provenance, times (``interrupted``: a partial sweep)."""
    # what the report names the variants by: the defaults now, not those installed when it is rebuilt
    defaults = {s: strategy_defaults(s) for s in dict.fromkeys(sc.strategy for sc in scenarios)}
    store.write_manifest(
        {
            "study": spec.name,
            "description": spec.description,
            # [cluster] (how the jobs ran, not what they computed) only where the spec sets it
            "spec": jsonable(spec.model_dump(mode="python", exclude={"cluster"} if _default_cluster(spec) else None)),
            STRATEGY_DEFAULTS: jsonable(defaults),
            "spec_path": str(spec_path),
            "command": sys.argv,
            "started": started,
            "finished": None if interrupted else _dt.datetime.now(_dt.UTC).isoformat(),
            "interrupted": interrupted,
            "timings": timings,
            **origin,
        }
    )


def _default_cluster(spec):
    return spec.cluster == type(spec.cluster)()


def _todo(scenarios, ids, done, log):
    """The scenarios still to run: not in ``done`` (stored), each id once."""
    todo, seen = [], set(done)
    for sc, rid in zip(scenarios, ids):
        if rid in seen:
            log(f"skip {run_name(sc, rid)} (stored)")
            continue
        seen.add(rid)
        todo.append(sc)
    return todo


def _plugin_files(plugins):
    """``[{path, sha256}]`` of the plugin files a study loads (its manifest records what ran)."""
    out = []
    for p in plugins:
        path = Path(p)
        digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
        out.append({"path": str(path), "sha256": digest})
    return out


def _execute_all(executor, fn, todo, store, progress, log, skipped, engine):
    """Run ``fn`` over ``todo`` on ``executor``, storing each run as it finishes, with a progress bar.

    ``skipped``: runs already stored; ``engine``: the study's (for the record of a run whose worker died).
    """
    if progress and todo and not kernels_cached():
        logger.warning(COMPILING)  # the bar would sit at 0 meanwhile
    bar = tqdm(total=len(todo), disable=not progress, unit="run", dynamic_ncols=True)
    failed = 0
    bar.set_postfix(failed=failed, skipped=skipped)
    try:
        for sc, (record, ts) in executor.map_unordered(fn, todo, fallback=partial(failed_run, engine=engine)):
            store.save_run(record, ts)
            failed += record["status"] != "ok"
            bar.update()
            bar.set_postfix(failed=failed, skipped=skipped)
            name = run_name(sc, record["run_id"])
            line = f"{record['status']:>14}  {name}  {record['wall_time']:.2f} s  {record['message']}"
            log(line)
    finally:
        store.flush()  # the runs waiting for their batch: written, whatever ended the loop
        bar.close()


def _finish(out, store, spec, spec_path, scenarios, ids, keep, origin, started, timings, log, executor, progress):
    """Merge the parts (keeping the stored runs ``keep``, all if None), write the manifest, the bound and the report.

    The manifest records ``selected_runs`` (this command's runs) and
    ``other_runs`` (stored runs outside them, kept by ``--resume``): the
    report says what it covers.  Ctrl-C during the bound or the report
    raises :class:`StudyInterrupted` saying the runs are stored and how to
    write the rest.
    """
    clock = time.perf_counter()
    part_files = store.consolidate(keep=keep)
    timings["consolidate"] = time.perf_counter() - clock
    selected = set(ids)
    other = int((~store.runs()["run_id"].isin(selected)).sum())
    origin = {**origin, "selected_runs": len(selected), "other_runs": other, "part_files": part_files}
    if other:
        logger.warning(
            f"{other} runs stored earlier outside this selection are kept in {out}; its report covers all "
            f"{len(selected) + other} stored runs"
        )
    _write_manifest(store, spec, spec_path, scenarios, origin, started, timings)
    try:
        if spec.bound.enabled:
            _bound(out, log, executor)
        _report(out, progress)
    except KeyboardInterrupt:
        stopped = StudyInterrupted(out, len(store.runs()))
        bound = f"`servoreduce bound {out}` and " if spec.bound.enabled and not (out / "bound.parquet").exists() else ""
        stopped.hint = f"every run is done; run {bound}`servoreduce report {out}` to write the rest"
        raise stopped from None


def _report(out, progress):
    """Write the report of ``out`` (its stages on a bar of their own with ``progress``); a failure is a warning."""
    from .report.build import STAGES

    bar = tqdm(total=len(STAGES), disable=not progress, desc="report", unit="stage", dynamic_ncols=True)

    def step(stage):
        if bar.n or stage != STAGES[0]:
            bar.update()
        bar.set_postfix_str(stage)

    try:
        build_report(out, step=step)
        bar.update(bar.total - bar.n)
    except Exception as exc:  # the runs are stored: a failing report must not hide them
        logger.warning(
            f"warning: the runs are stored in {out}, but its report failed ({type(exc).__name__}: {exc}); "
            f"`servoreduce --debug report {out}` shows why"
        )
    finally:
        bar.close()


def _bound(out, log, executor):
    """``bound.parquet`` at the end of a run, unless the executor has no worker left (then a warning says so)."""
    from .bound import compute_bound
    from .executors import WorkersLost

    try:
        if getattr(executor, "lost", None):
            raise WorkersLost(executor.lost)
        compute_bound(out, log=log, executor=executor)
    except WorkersLost as exc:
        logger.warning(f"warning: no bound computed ({exc}); `servoreduce bound {out}` computes it later")
