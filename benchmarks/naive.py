"""A naive baseline of the closed loop: ``python benchmarks/naive.py [--steps 300]``.

What a student writes first for the seed's case A (two-link arm, no limit):

* the CTC step solves the same backward-Euler residuals R5, R6, R7 as
  :class:`dynamics.ctc.CTCStep` (see its module docstring) by Newton-Raphson,
  but with a forward-difference Jacobian and ``np.linalg.solve``, through the
  model's generic Python interface;
* the plant integrates the index-1 DAE (accelerations from the augmented
  system ``[[M, Phi_q^T], [Phi_q, 0]]``) with ``scipy.integrate.solve_ivp``
  (RK45, adaptive) over each controller step with the torque held, and
  projects the state back onto the constraints after each step;
* the controller reads positions and the backward-difference velocity.

It must compute the same trajectory as :func:`reduction.simulate` (checked by
``tests/test_naive_baseline.py``); this file times it per closed-loop step
against the framework's whole case-A run and prints the ratio.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

#: Newton tolerance on the residual's infinity norm and iteration limit (as dynamics.ctc).
TOL, MAX_ITER = 1e-9, 25
#: Tolerances of the RK45 plant.
RTOL, ATOL = 1e-9, 1e-12


def residual(model, servo, P, D, h, q0, y0, t, x):
    """``[R5, R6, R7]`` (n + m + l,) of the CTC step at ``x = [y, lam, u]``.

    Parameters
    ----------
    model : dynamics.model.ConstrainedModel
    servo : servo-constraint object (``terms`` and ``jacobian``)
    P, D, h : float
        Gains (1/s^2, 1/s) and time step (s).
    q0, y0 : ndarray, shape (n,)
        Measured state at ``t_{i-1}`` (m, m/s).
    t : float
        ``t_i`` (s).
    x : ndarray, shape (n + m + l,)

    Returns
    -------
    ndarray, shape (n + m + l,)
    """
    n, m = model.n, model.m
    y, lam, u = x[:n], x[n : n + m], x[n + m :]
    q = q0 + h * y  # eq. 4
    phi_s, c, bias = servo.terms(q, t)
    G_q = servo.jacobian(q, t)
    R5 = model.mass @ (y - y0) / h - model.forces(q, y) + model.constraint_jacobian(q).T @ lam
    R5 = R5 - model.input_matrix(q) @ u
    R6 = model.constraints(q) / h**2
    R7 = G_q @ (y - y0) / h + bias + D * (G_q @ y + c) + P * phi_s
    return np.concatenate([R5, R6, R7])


def fd_jacobian(fun, x, f0):
    """Forward-difference Jacobian of ``fun`` at ``x`` where ``fun(x) = f0``."""
    J = np.empty((f0.size, x.size))
    for j in range(x.size):
        dx = np.sqrt(np.finfo(float).eps) * max(1.0, abs(x[j]))
        xp = x.copy()
        xp[j] += dx
        J[:, j] = (fun(xp) - f0) / dx
    return J


def ctc_step(model, servo, P, D, h, q0, y0, t, x0):
    """Newton-Raphson with a finite-difference Jacobian from the guess ``x0``.

    Returns
    -------
    x : ndarray, shape (n + m + l,)
        ``[y, lam, u]`` at ``t_i``.
    iterations : int

    Raises
    ------
    RuntimeError
        If Newton does not converge in ``MAX_ITER`` iterations.
    """

    def fun(x):
        return residual(model, servo, P, D, h, q0, y0, t, x)

    x = x0.copy()
    for it in range(MAX_ITER + 1):
        R = fun(x)
        if np.max(np.abs(R)) <= TOL:
            return x, it
        x = x - np.linalg.solve(fd_jacobian(fun, x, R), R)
    raise RuntimeError(f"naive Newton did not converge at t={t:.6g} s (residual {np.max(np.abs(R)):.3g})")


def accelerations(model, q, y, u):
    """``qdd`` (n,) of ``M qdd + Phi_q^T lam = F + H u``, ``Phi_q qdd = -Phi_q' y`` (augmented solve)."""
    n, m = model.n, model.m
    Phi_q = model.constraint_jacobian(q)
    A = np.zeros((n + m, n + m))
    A[:n, :n] = model.mass
    A[:n, n:] = Phi_q.T
    A[n:, :n] = Phi_q
    rhs = np.concatenate([model.forces(q, y) + model.input_matrix(q) @ u, -model.constraint_velocity_term(q, y)])
    return np.linalg.solve(A, rhs)[:n]


def project(model, q, y, iterations=3):
    """Mass-weighted projection of ``(q, y)`` onto ``phi(q) = 0`` and ``Phi_q y = 0``."""
    M_inv = np.linalg.inv(model.mass)
    for _ in range(iterations):
        Phi_q = model.constraint_jacobian(q)
        W = M_inv @ Phi_q.T
        q = q - W @ np.linalg.solve(Phi_q @ W, model.constraints(q))
    Phi_q = model.constraint_jacobian(q)
    W = M_inv @ Phi_q.T
    return q, y - W @ np.linalg.solve(Phi_q @ W, Phi_q @ y)


def plant_step(model, q, y, u, h):
    """Integrate the true dynamics over ``h`` (s) with ``u`` held: RK45, then projection."""
    n = model.n

    def rhs(_t, z):
        return np.concatenate([z[n:], accelerations(model, z[:n], z[n:], u)])

    sol = solve_ivp(rhs, (0.0, h), np.concatenate([q, y]), method="RK45", rtol=RTOL, atol=ATOL)
    if not sol.success:
        raise RuntimeError(f"solve_ivp: {sol.message}")
    return project(model, sol.y[:n, -1], sol.y[n:, -1])


@dataclass(frozen=True)
class NaiveResult:
    """Time histories of a naive run: ``t`` (T,), ``q`` (T, n), ``u`` (T, l) (NaN last), ``servo_error`` (T, l)."""

    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    servo_error: np.ndarray
    newton_iterations: np.ndarray


def naive_simulate(model, servo, q0, y0=None, *, h, n_steps, P, D):
    """The closed loop of SEED_CASES.md ("Loop") without limits, written plainly.

    Parameters
    ----------
    model : dynamics.model.ConstrainedModel
    servo : servo-constraint object
    q0, y0 : ndarray, shape (n,)
        Initial state (m, m/s), projected onto the constraints first; rest if ``y0`` is None.
    h : float
        Controller time step (s).
    n_steps : int
    P, D : float
        Gains (1/s^2, 1/s).

    Returns
    -------
    NaiveResult
    """
    n, m, l = model.n, model.m, model.l
    t = np.arange(n_steps + 1) * h
    q = np.zeros((n_steps + 1, n))
    u = np.full((n_steps + 1, l), np.nan)
    iters = np.zeros(n_steps + 1, dtype=int)
    q[0], y = project(model, np.asarray(q0, float), np.zeros(n) if y0 is None else np.asarray(y0, float))
    x = np.concatenate([y, np.zeros(m + l)])
    for k in range(n_steps):
        ym = y if k == 0 else (q[k] - q[k - 1]) / h  # backward-difference velocity
        x, iters[k] = ctc_step(model, servo, P, D, h, q[k], ym, t[k + 1], x)
        u[k] = x[n + m :]
        q[k + 1], y = plant_step(model, q[k], y, u[k], h)
    return NaiveResult(t, q, u, servo.errors(q, t), iters)


def seed_case(label="A"):
    """``(setup, strategy)`` of a seed case (``studies/seed_cases.toml``)."""
    from studies.runner import build
    from studies.spec import load_spec

    _, scenarios = load_spec(Path(__file__).resolve().parents[1] / "studies" / "seed_cases.toml")
    return build(next(s for s in scenarios if s.label == label))


def timed_rounds(run, steps, repeat):
    """Best wall times of the naive run (``steps``) and of whole framework runs, timed in turns.

    In each of ``repeat`` rounds the naive run once, then each engine's run
    once, or as often as fits in about 0.25 s for a fast engine.

    Returns
    -------
    walls : dict
        Seconds by ``"naive"`` and engine label (``nan`` where an engine refused).
    results : dict
        The framework's last result by engine label.
    errors : dict
        Why an engine refused, by label.
    """
    from timing import engine_label, engines

    from reduction import simulate

    setup, strategy = run
    fw = {engine_label(e): ({} if e is None else {"engine": e}) for e in engines()}
    args = (setup.model, setup.servo, np.array(setup.q0), None if setup.y0 is None else np.array(setup.y0))

    def naive():
        naive_simulate(*args, h=setup.h, n_steps=steps, P=setup.P, D=setup.D)

    walls, results, errors, inner = {"naive": float("inf")}, {}, {}, {"naive": 1}
    for col, a in fw.items():
        walls[col] = float("inf")
        try:
            t0 = time.perf_counter()
            simulate(setup, strategy, **a)  # warm up: compile or load the kernels
            inner[col] = min(20, max(1, int(0.25 / (time.perf_counter() - t0))))  # fast runs: more samples per round
        except Exception as exc:  # a benchmark reports an engine that cannot run the case, and goes on
            walls[col], errors[col] = float("nan"), f"{type(exc).__name__}: {exc}"
    for _ in range(repeat):
        for col in [c for c in walls if c not in errors]:
            for _ in range(inner[col]):
                t0 = time.perf_counter()
                if col == "naive":
                    naive()
                else:
                    results[col] = simulate(setup, strategy, **fw[col])
                walls[col] = min(walls[col], time.perf_counter() - t0)
    return walls, results, errors


def bench_naive(steps=300, repeat=3, figures=None):
    """Naive µs per closed-loop step of case A against the framework's whole case-A run, per engine.

    The naive run and the framework's runs are timed in turns, best of ``repeat``.

    Parameters
    ----------
    steps : int
        Steps of the naive run (its cost per step does not depend on the run's length).
    repeat : int
        Rounds; the best of them counts, naive and framework alike.
    figures : list or None
        ``(figure, value)`` rows for docs/benchmarks.md are appended here.

    Returns
    -------
    dict
        ``{"naive": us, engine: (us, ratio), ...}``.
    """
    from timing import fmt_us, steps_of

    walls, results, errors = timed_rounds(seed_case("A"), steps, repeat)
    naive_us = 1e6 * walls.pop("naive") / steps
    print(f"naive loop, case A ({steps} steps; FD-Jacobian Newton, RK45 plant): {naive_us:9.1f} us/step")
    out = {"naive": naive_us}
    for col, wall in walls.items():
        res = results.get(col)
        n = steps_of(res) if res is not None else 0
        us = 1e6 * wall / n if n else float("nan")
        ran = f", ran {res.engine}" if hasattr(res, "engine") else ""
        print(
            f"framework, case A, {n} steps ({col}{ran}): {fmt_us(us)} us/step "
            f"-> naive / framework = {naive_us / us:7.1f}x   (target >= 500x) {errors.get(col, '')}"
        )
        out[col] = (us, naive_us / us)
    if figures is not None:
        cols = list(walls)
        figures.append(
            (
                f"naive baseline (FD Newton, RK45 plant) vs framework, case A, µs/step ({' / '.join(cols)}); "
                "target ≥ 500×",
                f"{naive_us:.0f} vs " + " / ".join(f"{out[c][0]:.1f} ({out[c][1]:.0f}×)" for c in cols),
            )
        )
    return out


def main(argv=None):
    """Time the naive loop and the framework on case A (``--steps``, ``--repeat``)."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    bench_naive(args.steps, args.repeat)


if __name__ == "__main__":
    main()
