"""Benchmark: warm starts. A second ``dtmgen solve`` of the same scene and options reuses the cached
module: its ``generate`` time, and its overhead over the library call (the command's own wall
time less the library ``solve``'s total), measured side by side.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

ARGS = ["poisson2d", "--method", "dtm4", "--order", "6", "--spacing", "0.25", "--rho", "5"]


def cli(json_path: str, env: dict) -> tuple[float, dict]:
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "dtmgen", "solve", *ARGS, "--json", json_path], check=True, capture_output=True, env=env
    )
    return time.perf_counter() - start, json.load(open(json_path))


def main() -> None:
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "DTMGEN_CACHE": cache}
        out = os.path.join(cache, "r.json")
        cold_wall, cold = cli(out, env)
        warm_wall, warm = cli(out, env)
        # the same call in this process, for the interpreter + import cost of a fresh command
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import dtmgen.cli"], check=True, env=env)
        import_wall = time.perf_counter() - start
    print(
        f"first  dtmgen solve: wall {cold_wall:.3f} s, generate {cold['timings']['generate']:.3f} s, "
        f"library total {cold['timings']['total']:.3f} s"
    )
    print(
        f"second dtmgen solve: wall {warm_wall:.3f} s, generate {warm['timings']['generate']:.4f} s, "
        f"library total {warm['timings']['total']:.3f} s"
    )
    print(f"interpreter start + import of dtmgen.cli alone: {import_wall:.3f} s")
    print(
        f"second run, overhead over the library call excluding start-up and import: "
        f"{warm_wall - warm['timings']['total'] - import_wall:.3f} s"
    )


if __name__ == "__main__":
    main()
