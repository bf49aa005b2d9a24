"""Benchmark of the offline optimum: ``python benchmarks/bound.py``.

For the seed scenario (10 s, 5,000 steps, arctan speed 3 by default) at each
limit: the best per-step strategy's closed-loop run (``qp``, the lowest ISE of
the built-ins on this case), then the offline optimum started from its
torques on one core, once with each QP backend (``--backends``: the
default Riccati interior-point method, then the sparse Clarabel reference).
Prints per grid point and backend the ISE of the start and of the optimum,
their ratio, the QPs, the wall time and how it splits into linearization
(with the QP's assembly) and QP solves, and the relative difference of the
optimum's ISE from the first backend's.  The kernels are compiled (or loaded
from numba's cache) before the clock starts.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import dynamics  # noqa: E402
from reduction import RunSetup, simulate  # noqa: E402
from reduction.offline import integrated_squared_error, offline_optimum  # noqa: E402
from reduction.offline.qp import BACKENDS  # noqa: E402
from reduction.registry import make_strategy  # noqa: E402

Q0 = np.array([0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588])


def seed_case(speed):
    model = dynamics.two_link_arm()
    path = dynamics.make_path("arctan", width=0.4, speed=speed, t_center=5.0, x_center=0.0, y=-0.6)
    return model, dynamics.PointTracking(model.n, model.point_names.index("end"), path)


def timed_optima(setup, u_start, backends, **kwargs):
    """``[(backend, OfflineResult, wall s, CPU s)]``: the offline optimum from ``u_start`` with each QP backend.

    The CPU seconds (this process's) are the wall seconds of an idle core: on a machine shared with
    other work, the wall clock also counts the time the process waited.
    """
    out = []
    for backend in backends:
        t0, c0 = time.perf_counter(), time.process_time()
        opt = offline_optimum(setup, u_start, backend=backend, **kwargs)
        out.append((backend, opt, time.perf_counter() - t0, time.process_time() - c0))
    return out


def warm_up(model, servo, backends):
    """Compile (or load) the kernels the timed runs call, on a 0.1 s run."""
    setup = RunSetup(model, servo, Q0, h=0.002, duration=0.1, P=25.0, D=10.0, limits=0.02)
    run = simulate(setup, make_strategy("qp"))
    timed_optima(setup, run.u[:-1], backends, max_iter=1)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--limits", type=float, nargs="+", default=[0.02, 0.03, 0.04, 0.06], help="N m")
    p.add_argument("--speed", type=float, default=3.0, help="arctan speed, 1/s")
    p.add_argument("--duration", type=float, default=10.0, help="s")
    p.add_argument("--strategy", default="qp", help="the start's strategy")
    p.add_argument("--max-iter", type=int, default=60)
    p.add_argument("--tol", type=float, default=1e-4)
    p.add_argument("--backends", nargs="+", choices=BACKENDS, default=["riccati", "clarabel"], help="QP solvers")
    args = p.parse_args(argv)
    model, servo = seed_case(args.speed)
    h = 0.002
    warm_up(model, servo, args.backends)
    print(
        f"seed scenario, arctan speed {args.speed:g} 1/s, {args.duration:g} s ({int(round(args.duration / h))} steps), "
        f"start: {args.strategy}"
    )
    print(
        f"{'limit':>7} {'backend':>9} {'ISE start':>11} {'ISE opt':>11} {'ratio':>7} {'max|s| start':>13} "
        f"{'max|s| opt':>11} {'QPs':>4} {'wall s':>7} {'CPU s':>6} {'lin s':>6} {'QP s':>6} "
        f"{'ISE rel diff':>12}  status"
    )
    for limit in args.limits:
        setup = RunSetup(model, servo, Q0, h=h, duration=args.duration, P=25.0, D=10.0, limits=limit)
        run = simulate(setup, make_strategy(args.strategy))
        ise_run = integrated_squared_error(run.servo_error, h)
        late = run.t >= 2.0
        optima = timed_optima(setup, run.u[:-1], args.backends, max_iter=args.max_iter, tol=args.tol)
        first = optima[0][1].ise
        for backend, opt, wall, cpu in optima:
            lin = sum(e["linearize_time"] for e in opt.history)
            qp = sum(e["qp_time"] for e in opt.history)
            print(
                f"{limit:7.3f} {backend:>9} {ise_run:11.4e} {opt.ise:11.4e} {opt.ise / ise_run:7.3f} "
                f"{1e3 * np.abs(run.servo_error[late]).max():10.2f} mm "
                f"{1e3 * np.abs(opt.servo_error[late]).max():8.2f} mm "
                f"{opt.iterations:4d} {wall:7.2f} {cpu:6.2f} {lin:6.2f} {qp:6.2f} "
                f"{abs(opt.ise / first - 1):12.1e}  {opt.status}"
            )
    print(
        "max|s|: largest servo error component after t = 2 s; CPU s: this process's; lin s, QP s: wall; "
        "ISE rel diff: from the first backend's optimum"
    )


if __name__ == "__main__":
    main()
