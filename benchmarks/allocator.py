"""Benchmark: the runtime's allocator setting (dtmgen/runtime/allocator.py) against glibc's defaults.

Fresh processes, alternately with ``DTMGEN_SYSTEM_MALLOC=1`` (glibc's defaults) and without (the
setting), six rounds; each times the generated ``monomials`` at 4000 offsets (a derivative, as
the DTM-I fits take them) after one solve, and the whole warm ``solve`` of laplace2d at the
thesis's 629 nodes for each method (best of 15). Prints the best of the rounds side by side.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

ROUNDS = 6
CHILD = r"""
import json, time
import numpy as np
from dtmgen.runtime import solve

def best(fn, repeats):
    fn()
    return min((lambda t0: (fn(), time.perf_counter() - t0)[1])(time.perf_counter()) for _ in range(repeats))

out = {}
r = solve("laplace2d", method="dtm1", order=3, terms=6, spacing=0.25)
module = __import__("dtmgen").cached_module(r.scene, 3, 6, "dtm")
dx, dy = np.random.default_rng(0).uniform(-4, 4, size=(2, 81, 49))
out["monomials, 4000 offsets, derivative (1, 0)"] = best(lambda: module.monomials(dx, dy, derivative=(1, 0)), 300)
for method, opts in [("ssph", {"order": 2}), ("dtm1", {"order": 3, "terms": 6}), ("dtm3", {"order": 3, "terms": 6}),
                     ("dtm2", {"order": 3, "terms": 6})]:
    solve("laplace2d", method=method, spacing=0.25, **opts)
    times = [solve("laplace2d", method=method, spacing=0.25, **opts).timings["total"] for _ in range(15)]
    out[f"laplace2d {method} solve, 629 nodes"] = min(times)
print(json.dumps(out))
"""


def run(system: bool) -> dict:
    env = dict(os.environ)
    env.pop("DTMGEN_SYSTEM_MALLOC", None)
    if system:
        env["DTMGEN_SYSTEM_MALLOC"] = "1"
    done = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    rounds = {"glibc defaults": [], "dtmgen setting": []}
    for _ in range(ROUNDS):
        rounds["glibc defaults"].append(run(True))
        rounds["dtmgen setting"].append(run(False))
    print(f"{'':44} {'glibc defaults':>15} {'dtmgen setting':>15} {'ratio':>6}   (best of {ROUNDS} fresh processes)")
    for key in rounds["glibc defaults"][0]:
        a = min(r[key] for r in rounds["glibc defaults"])
        b = min(r[key] for r in rounds["dtmgen setting"])
        print(f"{key:44} {1e3 * a:12.3f} ms {1e3 * b:12.3f} ms {a / b:6.2f}")


if __name__ == "__main__":
    main()
