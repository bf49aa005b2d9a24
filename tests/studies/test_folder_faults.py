"""Results folders under faults: two writers, a crash at every step of the merge, corrupt files, bad paths."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

import studies.storage as storage
from studies.cli import main
from studies.lock import read_lock
from studies.storage import LOCK, ResultStore, folder_lock

ROOT = Path(__file__).resolve().parents[2]
SEED = str(ROOT / "studies" / "seed_cases.toml")


def _run_part(store, i, n=5):
    record = {"run_id": f"r{i}", "status": "ok", "value": float(i)}
    store.save_run(record, pd.DataFrame({"t": [0.002 * k for k in range(n)], "s1": float(i)}))


def _legacy_pair(store, i, n=5):
    """A run as a folder written before parts were one file holds it: a tidy time-series file, then a run file."""
    store.parts.mkdir(exist_ok=True)
    ts = pd.DataFrame({"run_id": f"r{i}", "t": [0.002 * k for k in range(n)], "signal": "s1", "value": float(i)})
    ts.to_parquet(store.parts / f"r{i}.ts.parquet")
    pd.DataFrame([{"run_id": f"r{i}", "status": "ok", "value": float(i)}]).to_parquet(store.parts / f"r{i}.run.parquet")


class Crash(BaseException):
    """Stands for a kill -9 at one step of the merge."""


@pytest.mark.parametrize("step", range(8))
def test_a_crash_at_any_step_of_the_merge_leaves_a_folder_resume_accepts(tmp_path, monkeypatch, step):
    store = ResultStore(tmp_path)
    for i in range(2):
        _run_part(store, i)
    store.consolidate()  # an earlier sweep's runs r0, r1 in the study files
    for i in range(2, 5):
        _run_part(store, i)
    calls = {"n": 0}

    def counted(real):
        def op(*a, **k):
            calls["n"] += 1
            if calls["n"] == step + 1:
                raise Crash
            return real(*a, **k)

        return op

    monkeypatch.setattr(storage.os, "replace", counted(os.replace))
    monkeypatch.setattr(Path, "unlink", counted(Path.unlink))
    try:
        store.consolidate()
    except Crash:
        pass
    monkeypatch.undo()
    again = ResultStore(tmp_path)
    assert again.finished_ids() == {f"r{i}" for i in range(5)}  # nothing lost, whatever the step
    again.consolidate()
    runs = pd.read_parquet(tmp_path / "runs.parquet")
    ts = pd.read_parquet(tmp_path / "timeseries.parquet")
    assert sorted(runs["run_id"]) == [f"r{i}" for i in range(5)]
    assert ts.groupby("run_id").size().to_dict() == {f"r{i}": 5 for i in range(5)}
    assert not (tmp_path / "parts").exists() and not list(tmp_path.glob(".*.tmp"))


def test_a_corrupt_part_is_set_aside_and_named(tmp_path, caplog):
    store = ResultStore(tmp_path)
    for i in range(3):
        _run_part(store, i)
    (tmp_path / "parts" / "r1.part.parquet").write_bytes(b"PAR1 truncated")
    (tmp_path / "parts" / "junk.part.parquet").write_bytes(b"not parquet")
    pd.DataFrame({"t": [0.0]}).to_parquet(tmp_path / "parts" / "norecord.part.parquet")  # Parquet, but no run record
    assert store.finished_ids() == {"r0", "r2"}
    assert "r1.part.parquet is not a readable part file" in caplog.text
    store.consolidate()
    assert sorted(pd.read_parquet(tmp_path / "runs.parquet")["run_id"]) == ["r0", "r2"]
    aside = sorted(p.name.split(".")[0] for p in (tmp_path / "parts" / "corrupt").iterdir())
    assert aside == ["junk", "norecord", "r1"]  # kept for whoever wants to look


def test_two_file_parts_of_an_older_folder_are_merged_and_corrupt_ones_set_aside(tmp_path, caplog):
    store = ResultStore(tmp_path)
    for i in range(3):
        _legacy_pair(store, i)
    _run_part(store, 3)  # a run stored after the upgrade, in the same folder
    (tmp_path / "parts" / "r1.run.parquet").write_bytes(b"PAR1 truncated")
    (tmp_path / "parts" / "r4.ts.parquet").write_bytes(b"a time series whose run file was never written")
    assert store.finished_ids() == {"r0", "r2", "r3"}
    assert "r1.run.parquet is not a readable Parquet file; set aside" in caplog.text
    store.consolidate()
    runs = pd.read_parquet(tmp_path / "runs.parquet")
    ts = pd.read_parquet(tmp_path / "timeseries.parquet")
    assert sorted(runs["run_id"]) == ["r0", "r2", "r3"]
    assert ts.groupby("run_id")["value"].agg(["size", "first"]).to_dict("index") == {
        f"r{i}": {"size": 5, "first": float(i)} for i in (0, 2, 3)
    }
    assert sorted(p.name for p in (tmp_path / "parts").iterdir()) == ["corrupt"]
    assert [p.name.split(".")[0] for p in (tmp_path / "parts" / "corrupt").iterdir()] == ["r1"]


def test_study_files_keep_the_tidy_layout_and_types(tmp_path):
    store = ResultStore(tmp_path)
    store.save_run({"run_id": "a", "status": "ok"}, pd.DataFrame({"t": [0.0, 0.5], "s1": [1.0, 2.0], "u1": [3, 4]}))
    store.save_run({"run_id": "b", "status": "invalid"}, pd.DataFrame({"t": pd.Series(dtype=float)}))  # no sample
    store.consolidate()
    schema = pq.read_schema(tmp_path / "timeseries.parquet")
    assert [(f.name, str(f.type)) for f in schema] == [
        ("run_id", "string"), ("t", "double"), ("signal", "string"), ("value", "double")
    ]  # fmt: skip
    ts = store.timeseries()
    assert ts.to_dict("list") == {
        "run_id": ["a"] * 4,
        "t": [0.0, 0.5, 0.0, 0.5],
        "signal": ["s1", "s1", "u1", "u1"],
        "value": [1.0, 2.0, 3.0, 4.0],
    }
    assert store.runs().set_index("run_id")["status"].to_dict() == {"a": "ok", "b": "invalid"}


def test_a_corrupt_study_file_is_one_line_for_report_and_set_aside_by_resume(seed_study, tmp_path, capsys):
    for name in ("runs.parquet", "timeseries.parquet", "manifest.json"):
        shutil.copy(seed_study / name, tmp_path / name)
    data = (tmp_path / "runs.parquet").read_bytes()
    (tmp_path / "runs.parquet").write_bytes(data[: len(data) // 2])  # truncated
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "runs.parquet: not a readable Parquet file" in err and "\n" not in err
    assert main(["run", SEED, "--out", str(tmp_path), "--resume", "--quiet"]) == 0  # recomputed, the bad file kept
    assert len(pd.read_parquet(tmp_path / "runs.parquet")) == 3
    assert [p.name.split(".")[0] for p in (tmp_path / "corrupt").iterdir()] == ["runs"]
    (tmp_path / "manifest.json").unlink()  # no manifest at all: the report says it lacks one
    assert main(["report", str(tmp_path)]) == 0
    assert "No manifest.json" in (tmp_path / "report.md").read_text()


def _copy_study(seed_study, folder):
    folder.mkdir()
    for name in ("runs.parquet", "timeseries.parquet", "manifest.json"):
        shutil.copy(seed_study / name, folder / name)
    return folder


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize(
    "damage, name, what",
    [
        ("not-json", "manifest.json", "not JSON"),
        ("json-list", "manifest.json", "expected a JSON object"),
        ("foreign-runs", "runs.parquet", "no run_id column"),
        ("corrupt-timeseries", "timeseries.parquet", "not a readable Parquet file"),
    ],
)
def test_report_on_a_damaged_study_file_is_one_line_naming_it(seed_study, tmp_path, capsys, damage, name, what):
    folder = _copy_study(seed_study, tmp_path / "study")
    if damage == "not-json":
        (folder / name).write_text('{"study": ')
    elif damage == "json-list":
        (folder / name).write_text("[1, 2]")
    elif damage == "foreign-runs":
        pd.DataFrame({"x": [1.0, 2.0]}).to_parquet(folder / name)
    else:
        _truncate(folder / name)
    for argv in (["report", str(folder)], ["report", str(folder), "--filter", "label=A", "--out", str(tmp_path / "f")]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"error: {folder / name}: {what}") and "\n" not in err, err
    assert not (folder / "report.md").exists()  # refused before anything is drawn


@pytest.mark.parametrize("damage", ["truncated-runs", "foreign-runs", "not-json", "json-list"])
def test_bound_on_a_damaged_study_file_is_one_line_naming_it(seed_study, tmp_path, capsys, damage):
    folder = _copy_study(seed_study, tmp_path / "study")
    name = "runs.parquet" if damage.endswith("runs") else "manifest.json"
    if damage == "truncated-runs":
        _truncate(folder / name)
    elif damage == "foreign-runs":
        pd.DataFrame({"x": [1.0]}).to_parquet(folder / name)
    else:
        (folder / name).write_text('{"spec": ' if damage == "not-json" else '["spec"]')
    assert main(["bound", str(folder), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {folder / name}: ") and "\n" not in err and "Error" not in err, err
    assert not (folder / "bound.parquet").exists()


def test_resume_over_an_unreadable_timeseries_rebuilds_it(seed_study, tmp_path, capsys):
    folder = _copy_study(seed_study, tmp_path / "study")
    before = pd.read_parquet(folder / "timeseries.parquet")
    _truncate(folder / "timeseries.parquet")
    assert main(["run", SEED, "--out", str(folder), "--resume", "--quiet"]) == 0
    after = pd.read_parquet(folder / "timeseries.parquet")  # readable again, every run's rows back
    key = ["run_id", "signal", "t"]
    pd.testing.assert_frame_equal(
        after.sort_values(key).reset_index(drop=True), before.sort_values(key).reset_index(drop=True)
    )
    assert [p.name.split(".")[0] for p in (folder / "corrupt").iterdir()] == ["timeseries"]  # the bad file kept
    assert "timeseries.parquet is not a readable Parquet file; its runs are rerun" in capsys.readouterr().out
    assert main(["report", str(folder)]) == 0


def test_one_writer_per_folder(tmp_path, capsys):
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        tmp_path.joinpath(LOCK).write_text(str(holder.pid))  # a live command holds the folder
        assert main(["run", SEED, "--out", str(tmp_path), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert f"another servoreduce command (pid {holder.pid}) is writing this folder" in err
        assert not (tmp_path / "runs.parquet").exists()
    finally:
        holder.kill()
        holder.wait()
    with folder_lock(tmp_path):  # the holder is gone: its stale lock is taken over
        assert read_lock(tmp_path / LOCK)["pid"] == os.getpid()
    assert not tmp_path.joinpath(LOCK).exists()


@pytest.mark.parametrize("where", ["a-file", "under-a-file"])
def test_an_output_path_that_cannot_be_a_folder_is_one_line(tmp_path, capsys, where):
    (tmp_path / "f").write_text("x")
    out = tmp_path / "f" if where == "a-file" else tmp_path / "f" / "out"
    assert main(["run", SEED, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and str(tmp_path / "f") in err


@pytest.mark.parametrize("kind", ["folder", "not-utf8"])
def test_a_spec_that_is_a_folder_or_not_text_is_one_line(tmp_path, capsys, kind):
    spec = tmp_path / "spec.toml"
    spec.mkdir() if kind == "folder" else spec.write_bytes(b"name = '\xff\xfe'\n")
    assert main(["validate", str(spec)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err


def test_a_second_ctrl_c_ends_at_once(tmp_path):
    spec = tmp_path / "long.toml"
    spec.write_text(Path(SEED).read_text().replace("duration = 10.0", "duration = 600.0"))
    cmd = [sys.executable, "-m", "studies.cli", "run", str(spec), "--out", str(tmp_path / "out"), "-j", "1", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not (tmp_path / "out" / LOCK).exists() and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # running its first run
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    t0 = time.time()
    proc.wait(timeout=20)
    # 130 from the handler, or killed by the SIGINT itself if it came while Python was exiting (a shell: 130 too)
    assert proc.returncode in (130, -signal.SIGINT) and time.time() - t0 < 10
    assert "Traceback" not in proc.stderr.read()


def test_a_cold_kernel_cache_is_detected_and_said_once(tmp_path):
    """With an empty numba cache the first run says it compiles; with the project's warm cache it does not."""
    probe = "from studies.limits import kernels_cached; print(kernels_cached())"
    cold = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}, check=True)  # fmt: skip
    assert cold.stdout.strip() == "False"
    from studies.study import COMPILING

    assert "once per install" in COMPILING
    import studies._worker  # noqa: F401  (a 10-step run: compiles the kernels, or loads them, into the cache)
    from studies.limits import kernels_cached

    assert kernels_cached()
