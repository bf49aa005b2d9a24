"""A run's id covers the kernels its engine ran: edit one, and exactly the runs that ran it recompute.

The kernel sources are hashed by path (:data:`reduction.loop.choice.KERNEL_SOURCES`); the tests point
them at copies in a temporary folder and edit a copy, so the package itself is never touched.
"""

import shutil
from pathlib import Path

import pandas as pd
import pytest

from reduction.loop import choice
from studies.cli import main
from studies.runner import run_engine, run_id
from studies.spec import load_spec

Q0 = "[0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]"


def spec_file(tmp_path):
    """Four short runs: ``seed`` and ``qp`` (active-set) run compiled, ``qp[backend=osqp]`` and ``lex`` in Python."""
    path = tmp_path / "identity.toml"
    path.write_text(
        'name = "identity"\n[scenario]\nduration = 0.4\nlimits = 0.04\n'
        f'trajectory = {{ kind = "arctan", speed = 3.0, t_center = 0.2 }}\ninitial_state = {{ q = {Q0} }}\n'
        '[[strategies]]\nname = "seed"\n[[strategies]]\nname = "qp"\n'
        '[[strategies]]\nname = "qp"\nparams = { backend = "osqp" }\n[[strategies]]\nname = "lex"\n'
        '[storage]\nsignals = ["s"]\nevery = 10\n'
    )
    return path


@pytest.fixture
def edit_kernel(tmp_path, monkeypatch):
    """Point the kernel digest at copies of the sources; returns ``edit(path)`` appending a line to one copy."""
    root = Path(choice.__file__).resolve().parents[2]
    copies = {}
    for p in {p for paths in choice.KERNEL_SOURCES.values() for p in paths}:
        copies[p] = tmp_path / "sources" / p.relative_to(root)
        copies[p].parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(p, copies[p])
    monkeypatch.setattr(
        choice, "KERNEL_SOURCES", {k: tuple(copies[p] for p in v) for k, v in choice.KERNEL_SOURCES.items()}
    )

    def edit(path):
        target = tmp_path / "sources" / path
        target.write_text(target.read_text() + "\n# edited\n")

    return edit


def ids_by_engine(path):
    _, runs = load_spec(path)
    return {run_id(sc): run_engine(sc) for sc in runs}


def test_the_engine_of_each_run_is_decided_before_it_runs(tmp_path):
    _, runs = load_spec(spec_file(tmp_path))
    assert [(sc.strategy, run_engine(sc)) for sc in runs] == [
        ("seed", "compiled"),
        ("qp", "compiled"),
        ("qp", "python"),
        ("lex", "python"),
    ]
    assert [run_engine(sc, "python") for sc in runs] == ["python"] * 4
    assert [run_engine(sc, "compiled") for sc in runs] == ["compiled", "compiled", None, None]  # refused: invalid


@pytest.mark.parametrize(
    "source, engines",
    [
        ("reduction/loop/compiled/strategies.py", {"compiled"}),
        ("dynamics/compiled/inplace.py", {"compiled"}),
        ("dynamics/compiled/kernels.py", {"python"}),
        ("dynamics/tolerances.py", {"compiled", "python"}),
    ],
)
def test_editing_a_kernel_changes_the_ids_of_exactly_the_runs_that_ran_it(tmp_path, edit_kernel, source, engines):
    path = spec_file(tmp_path)
    before = ids_by_engine(path)
    edit_kernel(source)
    after = ids_by_engine(path)
    assert list(before.values()) == list(after.values())
    for (old, ran), new in zip(before.items(), after):
        assert (old != new) == (ran in engines), (ran, source)


def test_resume_recomputes_exactly_the_runs_of_an_edited_kernel(tmp_path, edit_kernel, capsys):
    path, out = spec_file(tmp_path), tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "-j", "1", "--quiet"]) == 0
    first = pd.read_parquet(out / "runs.parquet").set_index("run_id")
    assert sorted(first["engine"]) == ["compiled", "compiled", "python", "python"]
    assert first.groupby("engine")["kernels"].nunique().to_dict() == {"compiled": 1, "python": 1}
    edit_kernel("reduction/loop/compiled/loop.py")
    capsys.readouterr()
    assert main(["run", str(path), "--out", str(out), "-j", "1", "--resume", "--verbose"]) == 0
    log = capsys.readouterr().out
    skipped = [line for line in log.splitlines() if line.startswith("skip ")]
    assert len(skipped) == 2 and all("qp[backend=osqp]" in s or "lex" in s for s in skipped), log
    runs = pd.read_parquet(out / "runs.parquet").set_index("run_id")
    recomputed = runs.index.difference(first.index)
    assert sorted(runs.loc[recomputed, "engine"]) == ["compiled", "compiled"]
    assert runs.loc[recomputed, "kernels"].nunique() == 1
    assert set(runs.loc[recomputed, "kernels"]).isdisjoint(first["kernels"])


def test_validate_says_which_runs_take_the_python_loop(tmp_path, capsys):
    assert main(["validate", str(spec_file(tmp_path))]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[2:]]
    assert [r[-1] for r in rows] == ["compiled", "compiled", "python", "python"]


def test_a_backend_without_kernel_is_refused_under_compiled(tmp_path, capsys):
    path = spec_file(tmp_path)
    assert main(["validate", str(path), "--set", "engine=compiled"]) != 0
    err = capsys.readouterr().err
    assert "strategy 'qp'" in err and "backend='osqp'" in err and "no kernels for" in err


def test_a_run_with_encoders_is_decided_like_the_loop_itself():
    """Encoders and a built-in estimator have kernels: the decision made before a run is the one ``simulate`` makes."""
    from reduction import simulate
    from studies.runner import build
    from studies.spec import resolve_scenario

    q0 = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]
    kalman = {"encoder_bits": 17, "estimator": "kalman"}
    for measurement, engine in (({}, "compiled"), ({"encoder_bits": 17}, "compiled"), (kalman, "compiled")):
        sc = resolve_scenario({"duration": 0.02, "initial_state": {"q": q0}, "measurement": measurement})
        assert run_engine(sc) == engine
        assert simulate(*build(sc)).engine == engine


def test_a_strategy_identity_covers_the_package_modules_its_module_imports(tmp_path):
    """mpc's id covers mpc_model, mpc_rate, mpc_solve and the qp backends it calls; seed's not mpc's modules."""
    from reduction.registry import package_sources

    root = Path(choice.__file__).resolve().parents[2]
    names = {p.relative_to(root).as_posix() for p in package_sources(root / "reduction" / "mpc.py")}
    assert {"reduction/mpc_model.py", "reduction/mpc_rate.py", "reduction/mpc_solve.py", "reduction/base.py"} <= names
    assert "reduction/qp/general.py" in names and "reduction/__init__.py" not in names
    seed = {p.relative_to(root).as_posix() for p in package_sources(root / "reduction" / "seed.py")}
    assert "reduction/mpc_model.py" not in seed and "reduction/base.py" in seed
    pkg = tmp_path / "pkg"  # a copy of a package: edit a module one strategy imports
    (pkg / "sub").mkdir(parents=True)
    for rel, text in {"__init__.py": "", "helper.py": "X = 1\n", "sub/__init__.py": "",
                      "sub/strategy.py": "from ..helper import X\nimport pkg.other\n", "other.py": "",
                      "unused.py": ""}.items():  # fmt: skip
        (pkg / rel).write_text(text)
    found = {p.relative_to(pkg).as_posix() for p in package_sources(pkg / "sub" / "strategy.py")}
    assert found == {"sub/strategy.py", "helper.py", "other.py"}  # not the package inits every import runs
