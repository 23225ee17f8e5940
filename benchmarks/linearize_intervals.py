"""Micro-benchmark: linearize all intervals of one trajectory (not a test).

For each robot: one ``jit(vmap(interval_sensitivities))`` of the state derivative over
N - 1 = 14 intervals with 10 RK4 substeps each; prints the compile time (persistent compile
cache disabled) and the median per-call time over 20 calls.

    .venv/bin/python -m benchmarks.linearize_intervals [--robots monopod biped half_cheetah]
"""
import argparse
import statistics
import time

import ciscvx_core  # noqa: F401  (float64 and XLA flags before jax is used)
import jax
import jax.numpy as jnp
import numpy as np

from ciscvx_core import dynamics as D
from ciscvx_core.dynamics import check
from ciscvx_core.robots import ROBOT_NAMES, load_robot


def batch(model, n_int, rng):
    qpos, qvel, ctrl = check.sample_states(model, rng, n_int + 1)
    x = jnp.stack([jnp.concatenate(D.from_mujoco(model, a, b)) for a, b in zip(qpos, qvel)])
    nc = model.n_contacts
    U = jnp.stack([D.join_control(model, model.actuator_gear * c,
                                  np.column_stack([rng.uniform(-20, 20, nc),
                                                   rng.uniform(10, 100, nc)]),
                                  rng.uniform(0, 1, nc)) for c in ctrl])
    return x[:-1], U[:-1], U[1:], jnp.full(n_int, 0.1)


def bench(model, terrain, n_int, substeps, calls, acceleration):
    rhs = D.make_rhs(model, terrain, acceleration=acceleration)
    f = jax.jit(jax.vmap(lambda x0, u0, u1, s: D.interval_sensitivities(rhs, x0, u0, u1, s,
                                                                        substeps)))
    args = batch(model, n_int, np.random.default_rng(0))
    t0 = time.perf_counter()
    compiled = f.lower(*args).compile()
    t_compile = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))
    times, cpu = [], []
    for _ in range(calls):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return t_compile, statistics.median(times), statistics.median(cpu), compiled(*args)


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--robots', nargs='+', default=list(ROBOT_NAMES))
    p.add_argument('--nodes', type=int, default=15)
    p.add_argument('--substeps', type=int, default=10)
    p.add_argument('--calls', type=int, default=20)
    p.add_argument('--variants', nargs='+', default=['plain', 'schur'],
                   help='acceleration implementations to time (plain, schur)')
    a = p.parse_args()
    jax.config.update('jax_enable_compilation_cache', False)
    terrain = D.Terrain('sinusoid', amplitude=0.05, wavelength=1.5)
    print('linearize %d intervals x %d RK4 substeps, jit(vmap(interval_sensitivities)), '
          'float64, %s' % (a.nodes - 1, a.substeps, jax.devices()[0].platform))
    print('| robot (nx/nu) | variant | compile [s] | per call [ms] | CPU per call [ms] '
          '| max |diff| vs first |')
    print('|---|---|---|---|---|---|')
    for name in a.robots:
        model = load_robot(name)
        ref = None
        for var in a.variants:
            tc, tm, tcpu, out = bench(model, terrain, a.nodes - 1, a.substeps, a.calls, var)
            if ref is None:
                ref = out
            diff = max(float(jnp.abs(o - r).max()) for o, r in zip(out, ref))
            print('| %s (%d/%d) | %s | %.2f | %.2f | %.2f | %.1e |'
                  % (name, model.nx, model.nu, var, tc, 1e3 * tm, 1e3 * tcpu, diff), flush=True)


if __name__ == '__main__':
    main()
