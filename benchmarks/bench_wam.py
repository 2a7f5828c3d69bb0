"""Benchmark: the simulated WAM's cost (physics, impedance controller, one control period).

Side by side in one process, BLAS pinned to one thread:

* ``physics``: raw ``mj_step`` of the arm + table + block model (zero torques), the floor;
* ``ours``: ``mj_step1`` + :class:`ImpedanceController.compute` + ``mj_step2`` per step;
* ``naive``: the same control law written the direct way (``mj_fullM`` + ``np.linalg.inv``,
  ``np.cross``, fresh arrays every step), the peer our preallocated version is measured
  against (``ratio`` = naive time / ours);
* ``command``: :meth:`WamArm.command`, one 10 ms control period at 100 Hz over a 1 kHz
  simulation (10 controlled steps + contact scan + touch + odometry), in free space and
  sliding on the table, as milliseconds per period and as a share of real time.

Run: ``python benchmarks/bench_wam.py [--steps 5000] [--periods 500]``.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from threadpoolctl import threadpool_limits

from blindsearch.control.wam import HOME_Q, WamArm
from blindsearch.scene import Scene


def naive_compute(arm: WamArm, v_cmd: np.ndarray) -> None:
    """The controller's law, written without care for allocation (the peer)."""
    m, d, c, g = arm.model, arm.data, arm.controller, arm.gains
    sid = arm.site_id
    x = d.site_xpos[sid].copy()
    axis = d.site_xmat[sid].reshape(3, 3)[:, 2].copy()
    jacp = np.zeros((3, m.nv))
    jacr = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, sid)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    Minv = np.linalg.inv(M)
    prev = c.x_ref.copy()
    c.x_ref = np.clip(c.x_ref + v_cmd * c.dt, c.ws_lo, c.ws_hi)
    e = np.clip(c.x_ref - x, -g.leash, g.leash)
    c.x_ref = x + e
    v_ref = (c.x_ref - prev) / c.dt
    tilt = np.arccos(np.clip(-axis[2], -1, 1))
    u = np.cross(axis, np.array([0.0, 0.0, -1.0]))
    p1 = np.cross(axis, np.array([1.0, 0.0, 0.0]))
    p1 /= np.linalg.norm(p1)
    P = np.stack([p1, np.cross(axis, p1)])
    tq = -g.rot_damping * (jacr @ d.qvel)
    if np.linalg.norm(u) > 1e-12:
        k = g.rot_stiffness * tilt
        if tilt > np.radians(g.max_tilt_deg):
            k += g.tilt_limit_stiffness * (tilt - np.radians(g.max_tilt_deg))
        tq += k * u / np.linalg.norm(u)
    J = np.vstack([jacp, P @ jacr])
    F = np.concatenate([g.stiffness * e + g.damping * (v_ref - jacp @ d.qvel), P @ tq])
    lam = np.linalg.inv(J @ Minv @ J.T)
    a0 = g.posture_stiffness * (c.q_posture - d.qpos) - g.posture_damping * d.qvel
    tau0 = M @ a0
    N_T = np.eye(m.nv) - J.T @ lam @ J @ Minv
    tau = J.T @ F + N_T @ tau0 + d.qfrc_bias
    d.ctrl[:] = np.clip(tau, c.lo, c.hi)


def rate(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - t0)


def measure(steps: int = 5000, periods: int = 500) -> dict:
    """Steps a second of raw ``mj_step``, ours and the naive law; control periods a second
    of ``WamArm.command`` in free space and sliding on the table."""
    threadpool_limits(1)
    scene = Scene.default()
    arm = WamArm(scene)
    m, d = arm.model, arm.data
    v = np.array([0.03, 0.02, 0.0])

    def physics():
        mujoco.mj_step(m, d)

    def ours():
        mujoco.mj_step1(m, d)
        arm.controller.compute(v)
        mujoco.mj_step2(m, d)

    def naive():
        mujoco.mj_step1(m, d)
        naive_compute(arm, v)
        mujoco.mj_step2(m, d)

    results = {}
    for name, fn in (("physics", physics), ("ours", ours), ("naive", naive)):
        arm.reset([0.0, -0.1, 0.1], q=HOME_Q)
        fn()  # warm
        results[name] = rate(fn, steps)
    arm.reset([0.0, -0.15, 0.1])
    free = rate(lambda: arm.command(v), periods)
    arm.reset([0.0, -0.15, scene.table_top + 0.02])
    for _ in range(50):
        arm.command([0.0, 0.0, -0.05])
    slide = rate(lambda: arm.command([0.0, 0.05, -0.02]), periods)
    return {**results, "command_free": free, "command_sliding": slide,
            "period_s": 1.0 / arm.control_rate, "substeps": arm.n_substeps,
            "mujoco": mujoco.__version__}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--periods", type=int, default=500)
    args = ap.parse_args()
    r = measure(args.steps, args.periods)
    results, free, slide, period = r, r["command_free"], r["command_sliding"], r["period_s"]
    print(f"MuJoCo {r['mujoco']}, {r['substeps']} substeps per control period, "
          f"{args.steps} steps / {args.periods} periods, BLAS 1 thread")
    print("| measure | rate | per unit |")
    print("| --- | --- | --- |")
    for name in ("physics", "ours", "naive"):
        print(f"| {name} (steps/s) | {results[name]:,.0f} | {1e6 / results[name]:.1f} us |")
    print(f"| ratio naive/ours | {results['ours'] / results['naive']:.2f}x | |")
    print(f"| ratio physics/ours | {results['physics'] / results['ours']:.2f}x | |")
    for name, r in (("command, free space", free), ("command, sliding", slide)):
        print(f"| {name} (periods/s) | {r:,.0f} | {1e3 / r:.3f} ms "
              f"= {100 * (1.0 / r) / period:.1f} % of real time |")


if __name__ == "__main__":
    main()
