"""Cases shared by the benchmark scripts (run as ``python benchmarks/NAME.py``, so this directory
is on the path)."""

from __future__ import annotations

from collections.abc import Iterator

from dtmgen.runtime import uniform_grid
from dtmgen.scene import load_scene


def thesis_sized() -> Iterator[tuple[str, object, dict]]:
    """``(label, scene, solve options)`` of the thesis's timed runs that miss a thousandth of its
    CPU times or come closest: SSPH and DTM-II on laplace2d at 629 nodes (Table 5.6, DTM-II at
    order 3 with 6 terms, Eq. 5.12) and on the plate at 793 nodes (Table 5.8)."""
    plate = load_scene("plate")
    grid = uniform_grid(plate, counts=(61, 13))
    yield "laplace2d ssph o2, 629", "laplace2d", dict(method="ssph", order=2, spacing=0.25)
    yield "laplace2d dtm2 o3, 629", "laplace2d", dict(method="dtm2", order=3, terms=6, spacing=0.25)
    yield "plate ssph o2, 793", plate, dict(method="ssph", order=2, nodes=grid)
    yield "plate dtm2 o2, 793", plate, dict(method="dtm2", order=2, nodes=grid)
