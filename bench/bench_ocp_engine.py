"""Benchmark of the generic collocation engine (worker/ocp) on a scalable problem.

Problem: an n-link planar chain (point masses, absolute angles) in the implicit form the
cyclist models use: x = [q, qd, tau], u = dtau/dt, z = qdd,
f = [qd, qdd, u], g = M(q) qdd + c(q, qd) + G(q) - tau = 0;
move from hanging at rest to a bent pose at rest in 2 s, min int (|tau|^2 + 1e-3 |u|^2) dt,
with a path constraint on the tip height.

Each configuration runs in its own process so peak memory (ru_maxrss) is per run.
Usage: OMP_NUM_THREADS=1 .venv/bin/python bench/bench_ocp_engine.py [--links 4] [--quick]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import resource
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

from worker.ocp import OCP, IpoptOptions, Phase, solve  # noqa: E402

G = 9.81


def chain(n: int, T: float = 2.0) -> OCP:
    m, l = np.ones(n), np.full(n, 0.5)
    S = np.cumsum(m[::-1])[::-1]  # mass at and beyond each joint
    q_f = np.linspace(0.6, 1.2, n) * np.array([(-1) ** i for i in range(n)])
    states = (
        [f"q{i}" for i in range(n)] + [f"qd{i}" for i in range(n)] + [f"tau{i}" for i in range(n)]
    )

    def inverse_dynamics(x, u, z, p):
        q, qd, tau, qdd = x[:n], x[n : 2 * n], x[2 * n :], z
        res = []
        for i in range(n):
            r = G * l[i] * S[i] * ca.sin(q[i]) - tau[i]
            for j in range(n):
                s = S[max(i, j)] * l[i] * l[j]
                r += s * (ca.cos(q[i] - q[j]) * qdd[j] + ca.sin(q[i] - q[j]) * qd[j] ** 2)
            res.append(r)
        return ca.vertcat(*res)

    def tip_height(x, u, z, p):
        return ca.vertcat(-sum(l[i] * ca.cos(x[i]) for i in range(n)))

    ph = Phase(
        "move",
        states,
        [f"dtau{i}" for i in range(n)],
        algebraics=[f"qdd{i}" for i in range(n)],
        dynamics=lambda x, u, z, p: ca.vertcat(x[n : 2 * n], z, u),
        algebraic=inverse_dynamics,
        path=tip_height,
        path_bounds=([-0.5 * n], [0.5 * n]),
        lagrange=lambda x, u, z, p: ca.sumsqr(x[2 * n :]) + 1e-3 * ca.sumsqr(u),
        duration=T,
        x_bounds={
            **{f"q{i}": (-np.pi, np.pi) for i in range(n)},
            **{f"qd{i}": (-20, 20) for i in range(n)},
            **{f"tau{i}": (-200, 200) for i in range(n)},
        },
        u_bounds={f"dtau{i}": (-2000, 2000) for i in range(n)},
        z_bounds={f"qdd{i}": (-500, 500) for i in range(n)},
        x0_bounds={**{f"q{i}": (0, 0) for i in range(n)}, **{f"qd{i}": (0, 0) for i in range(n)}},
        xf_bounds={
            **{f"q{i}": (q_f[i], q_f[i]) for i in range(n)},
            **{f"qd{i}": (0, 0) for i in range(n)},
        },
        algebraic_scale=10.0,
    )
    return OCP([ph], objective_scale=100.0)


def _cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def run(cfg: dict, queue: mp.Queue) -> None:
    t, c = time.perf_counter(), _cpu()
    ocp = chain(cfg["links"])
    opts = IpoptOptions()
    jit = cfg.get("jit", False)
    if cfg.get("continuation"):
        # Mesh continuation: N/4 -> N/2 -> N, each warm-started from the previous solution.
        r, iters = None, []
        for n in (cfg["N"] // 4, cfg["N"] // 2, cfg["N"]):
            r = solve(
                ocp,
                mesh=n,
                scheme=cfg["scheme"],
                map_mode=cfg["map"],
                options=opts,
                guess=None if r is None else r.to_guess(),
                jit=jit,
            )
            iters.append(r.stats["iterations"])
    else:
        r = solve(
            ocp, mesh=cfg["N"], scheme=cfg["scheme"], map_mode=cfg["map"], options=opts, jit=jit
        )
        iters = [r.stats["iterations"]]
    wall, cpu = time.perf_counter() - t, _cpu() - c
    st = r.stats
    queue.put(
        {
            **cfg,
            "build": st["t_build"],
            "solve": st["t_solve"],
            "wall": wall,
            "cpu": cpu,
            "iters": "+".join(map(str, iters)),
            "status": st["status"],
            "J": r.objective,
            "hess": st["timings"].get("t_wall_nlp_hess_l", float("nan")),
            "jac": st["timings"].get("t_wall_nlp_jac_g", float("nan")),
            "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        }
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--links", type=int, default=4)
    ap.add_argument("--meshes", type=int, nargs="+", default=[50, 100, 200, 400])
    ap.add_argument("--quick", action="store_true", help="one mesh, serial only")
    ap.add_argument("--jit", action="store_true", help="also run with compiled interval functions")
    a = ap.parse_args()
    meshes = a.meshes[:1] if a.quick else a.meshes
    variants = (
        [{"map": "serial"}]
        if a.quick
        else [{"map": "serial"}, {"map": "thread"}, {"map": "serial", "continuation": True}]
    )
    if a.jit:
        variants.append({"map": "serial", "jit": True})
    ctx = mp.get_context("spawn")
    print(
        f"{a.links}-link chain, implicit dynamics. Times in s: build = transcription + "
        "nlpsol (derivatives), solve = IPOPT wall, cpu = process CPU (robust when the machine "
        "is shared), hess/jac = IPOPT wall in nlp_hess_l / nlp_jac_g; cont = warm-started "
        "mesh continuation N/4 -> N/2 -> N (build/solve of the last mesh, wall/cpu total)."
    )
    print(
        f"{'scheme':16s} {'variant':12s} {'N':>5s} {'build':>6s} {'solve':>7s} {'wall':>7s} "
        f"{'cpu':>7s} {'iters':>11s} {'hess':>6s} {'jac':>6s} {'rssMB':>6s} {'objective':>10s}"
        " status"
    )
    for scheme in ("trapezoidal", "hermite-simpson"):
        for N in meshes:
            for var in variants:
                cfg = {"links": a.links, "N": N, "scheme": scheme, **var}
                q = ctx.Queue()
                p = ctx.Process(target=run, args=(cfg, q))
                p.start()
                r = q.get()
                p.join()
                name = "cont" if var.get("continuation") else ("jit" if var.get("jit") else "")
                name = f"{var['map']}{'+' + name if name else ''}"
                print(
                    f"{scheme:16s} {name:12s} {N:5d} {r['build']:6.2f} {r['solve']:7.2f} "
                    f"{r['wall']:7.2f} {r['cpu']:7.2f} {r['iters']:>11s} {r['hess']:6.2f} "
                    f"{r['jac']:6.2f} {r['rss_mb']:6.0f} {r['J']:10.6g} {r['status']}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
