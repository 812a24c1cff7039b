"""Benchmark: the stability maps of the shipped scenes bvp1d and poisson2d (docs/stability.md)."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from dtmgen.studies.stability import stability

THESIS = {
    "ssph@171": 1.8,
    "ssph@629": 2.0,
    "dtm1@171": 2.0,
    "dtm2@171": 2.0,
    "dtm3@171": 2.0,
    "dtm2@629": 2.2,
    "dtm3@629": 2.2,
}


def main() -> None:
    summaries = {}
    for scene in ("bvp1d", "poisson2d"):
        start = time.perf_counter()
        summaries[scene] = stability(scene, Path(f"docs/stability-runs/{scene}"))
        summaries[scene]["wall_s"] = time.perf_counter() - start
        for fig in summaries[scene]["figures"]:
            shutil.copy(fig, Path("docs/figures") / Path(fig).name)
    Path("docs/stability-runs/summary.json").write_text(json.dumps(summaries, indent=1, default=str))
    print(json.dumps({s: v["stable_h"] for s, v in summaries.items()}, indent=1))


if __name__ == "__main__":
    main()
