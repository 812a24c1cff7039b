"""The checkouts a side-by-side benchmark runs: this one and, where given, a baseline."""

from __future__ import annotations

from pathlib import Path

from benchmarks.suite import ROOT


def checkouts(baseline: str, quick: bool) -> dict[str, Path]:
    """``{"this checkout": ROOT}`` and, with ``baseline`` (a path to another dtmgen checkout, e.g.
    ``git worktree add /tmp/base COMMIT``) outside a quick run, ``"baseline"``: refused where that
    path holds no dtmgen package."""
    sources = {"this checkout": ROOT}
    if baseline and not quick:
        sources["baseline"] = Path(baseline).resolve()
        if not (sources["baseline"] / "dtmgen" / "__init__.py").exists():
            raise FileNotFoundError(f"{baseline} is not a dtmgen checkout")
    return sources
