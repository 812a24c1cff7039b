"""Energy of the 1D wave over 100 periods per integrator (docs/transient.md).

wave1d (u_tt = u_xx on [0, 1], fixed ends, u = sin(pi x) cos(pi t), period 2) from t = 0 to 200 on
dtm4 order 4, spacing 1/20 (21 nodes). The energy is the discrete one the driver records,
E = (v_I . v_I - u_I . (K_I u)) / 2 over the interior rows (K_I the collocated u_xx); reported: the
largest relative change of E over the run, E at the end over E at the start, and the L2 error at
t = 200 (phase and amplitude together).

    python benchmarks/wave_energy.py
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from dtmgen.drivers.transient import TransientError, _energy, integrate, space_operator, stability_limit
from dtmgen.options import SolveOptions
from dtmgen.scene.time import load_transient_scene

PERIODS = 100
RUNS = (("taylor", 3, 0.01), ("taylor", 4, 0.01), ("taylor", 4, 0.04), ("taylor", 8, 0.04), ("taylor", 8, 0.01))
RUNS += (("cn", None, 0.01), ("cn", None, 0.002), ("taylor", 2, 0.01), ("taylor", 6, 0.01))


def main() -> None:
    base = load_transient_scene("wave1d")
    scene = replace(base, time=replace(base.time, stop=2.0 * PERIODS))
    options = SolveOptions(method="dtm4", order=4, spacing=1 / 20)
    op = space_operator(scene, options)
    x = op.nodes.points[:, 0]
    exact = [
        _energy(op, np.sin(np.pi * x) * np.cos(np.pi * t), -np.pi * np.sin(np.pi * x) * np.sin(np.pi * t))
        for t in np.linspace(0, 2, 201)
    ]
    floor = (max(exact) - min(exact)) / exact[0]
    print(f"the exact solution at the nodes: E varies by {floor:.3g} of E(0) over a period (the energy's own floor)")
    print(
        "| integrator | order | dt | steps | largest relative energy change | E(200) / E(0) "
        "| L2 error at t = 200 (%) | seconds |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for integrator, q, dt in RUNS:
        start = time.perf_counter()
        try:
            r = integrate(scene, options, operator=op, integrator=integrator, time_order=q, dt=dt)
        except TransientError:
            limit = stability_limit(op, q).limit
            print(f"| {integrator} | {q} | {dt:g} | - | refused before stepping: limit dt <= {limit:.3g} | | | |")
            continue
        seconds = time.perf_counter() - start
        e = [h["energy"] for h in r.history]
        print(
            f"| {r.integrator} | {r.time_order} | {r.dt:g} | {r.steps} | {r.extra['energy_drift']:.3g} | "
            f"{e[-1] / e[0]:.9f} | {r.l2_error_percent:.3g} | {seconds:.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
