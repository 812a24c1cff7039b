"""The compiled local solve (runtime/methods/compiled_fit.py, ``local_solve="compiled"``): the same
operators, conditions, known-part products and (each node its own pattern) known-part offsets as
the numpy normal equations (``normal``) to 1e-12, the same fallback to QR past NORMAL_CONDITION and
the same refusals; without numba a clear OptionError, and ``import dtmgen`` never imports numba."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from importlib import resources

import numpy as np
import pytest

import dtmgen.runtime.methods.compiled_fit as compiled_fit
from dtmgen import SolveOptions
from dtmgen.options import OptionError
from dtmgen.runtime import jittered_grid
from dtmgen.runtime.local_algebra import NORMAL_CONDITION, LocalSystemError
from dtmgen.runtime.methods import REGISTRY
from dtmgen.runtime.methods.base import known_offset
from dtmgen.runtime.methods.least_squares import least_squares_patterns
from dtmgen.runtime.solver import discretise, prepare
from dtmgen.scene import load_scene, scene_from_toml
from tests.runtime.test_methods import _nodes, _patterns

needs_numba = pytest.mark.skipif(not compiled_fit.available(), reason="numba is not installed (pip install numba)")


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def _both(patterns, known: bool):
    normal = least_squares_patterns(dataclasses.replace(patterns, local_solve="normal"), known)
    compiled = least_squares_patterns(dataclasses.replace(patterns, local_solve="compiled"), known)
    return normal, compiled


@needs_numba
@pytest.mark.parametrize(("method", "family"), [("ssph", "ssph"), ("dtm4", "dtm")])
def test_the_compiled_fit_is_the_normal_equations_fit(method, family):
    """An interior pattern (condition 5.6, Cholesky) and a one-sided edge pattern (past
    NORMAL_CONDITION for SSPH: QR in both), with and without the known part's products ``G``, and
    with the columns equilibrated (a varying spacing's scaling)."""
    patterns, _, _ = _patterns(family, method)
    columns = np.random.default_rng(4).uniform(0.5, 2.0, (patterns.count, patterns.basis.n_free))
    for block in (patterns, dataclasses.replace(patterns, columns=columns)):
        for known in (False, True):
            (ops, cond, G), (c_ops, c_cond, c_G) = _both(block, known)
            assert _relative(c_ops, ops) <= 1e-12
            assert np.allclose(c_cond, cond, rtol=1e-12, atol=0)
            assert (G is None) == (c_G is None) == (not known)
            if known:
                assert _relative(c_G, G) <= 1e-12
    _, condition, _ = _both(patterns, False)[1]
    assert condition[0] < NORMAL_CONDITION and (family == "dtm" or condition[1] >= NORMAL_CONDITION)


@needs_numba
def test_patterns_past_the_cholesky_limit_or_not_factored_take_qr_as_the_normal_path_does():
    """Neighbours squeezed towards a line (conditions past NORMAL_CONDITION), and a pattern whose
    neighbours all sit at one point (C singular: the Cholesky fails, QR then the SVD solve it):
    operators and conditions those of ``normal``, which solves both by QR."""
    patterns, _, _ = _patterns("ssph", "ssph")
    squeezed = patterns.offsets @ np.array([[1.0, 1.0], [0.0, 1e-2]])
    collapsed = np.where(patterns.mask[..., None] > 0, 0.5, 0.0) * np.ones_like(patterns.offsets)
    offsets = np.concatenate([patterns.offsets, squeezed, collapsed])
    block = dataclasses.replace(patterns, offsets=offsets, mask=np.concatenate([patterns.mask] * 3))
    (ops, cond, G), (c_ops, c_cond, c_G) = _both(block, True)
    assert (cond[2:] >= NORMAL_CONDITION).all() and cond[0] < NORMAL_CONDITION
    assert cond[4:].min() > 1e15  # rank-deficient: the SVD's ratio, as normal reports it
    assert np.array_equal(c_cond[2:], cond[2:])  # the same QR (and SVD) solve
    assert np.array_equal(c_ops[2:], ops[2:]) and np.array_equal(c_G[2:], G[2:])
    assert _relative(c_ops[:2], ops[:2]) <= 1e-12


@needs_numba
def test_a_refused_compiled_fit_is_refused_as_the_normal_one():
    patterns, _, _ = _patterns("ssph", "ssph")
    messages = []
    for how in ("normal", "compiled"):
        with pytest.raises(LocalSystemError) as refused:
            REGISTRY["ssph"].fit(dataclasses.replace(patterns, local_solve=how), _nodes(max_condition=10.0))
        messages.append(str(refused.value))
    assert messages[0] == messages[1] and "node 1" in messages[0]


@needs_numba
def test_offsets_applied_in_the_kernel_are_the_known_part_products():
    """Each pattern one node's (scattered nodes): the kernel's offsets ``-H kappa`` (the known part
    at the neighbours) equal ``-G K s`` from the numpy normal equations' ``G`` to 1e-12, for
    patterns the Cholesky takes and for those passed on to QR (squeezed towards a line), with the
    columns equilibrated or not; the operators and conditions are those without offsets."""
    patterns, _, _ = _patterns("dtm", "dtm4")
    squeezed = patterns.offsets @ np.array([[1.0, 1.0], [0.0, 1e-2]])
    block = dataclasses.replace(
        patterns, offsets=np.concatenate([patterns.offsets, squeezed]), mask=np.concatenate([patterns.mask] * 2)
    )
    known = block.basis.known
    sources = np.random.default_rng(5).standard_normal((block.count, known.shape[-1]))
    columns = np.random.default_rng(6).uniform(0.5, 2.0, (block.count, block.basis.n_free))
    for fitted in (block, dataclasses.replace(block, columns=columns)):
        ops, cond, G = least_squares_patterns(dataclasses.replace(fitted, local_solve="normal"), True)
        compiled = dataclasses.replace(fitted, local_solve="compiled")
        c_ops, c_cond, offset = compiled_fit.compiled_least_squares_patterns(
            compiled, True, least_squares_patterns, sources=sources
        )
        expected = known_offset(G, known, slice(None), sources)
        assert offset.shape == (block.count, block.basis.n_free)
        assert _relative(offset, expected) <= 1e-12
        assert _relative(c_ops, ops) <= 1e-12 and np.allclose(c_cond, cond, rtol=1e-12, atol=0)
        assert (c_cond[2:] >= NORMAL_CONDITION).all() and (c_cond[:2] < NORMAL_CONDITION).all()  # both paths


@needs_numba
@pytest.mark.parametrize("count", [1, 8, 19])
def test_patterns_fitted_side_by_side_get_what_each_gets_alone(count):
    """The kernel fits its patterns in groups of GROUP side by side: ``count`` distinct patterns
    (one short group, whole groups, two groups and a short one), among them patterns the Cholesky
    refuses (neighbours at one point) and patterns past NORMAL_CONDITION (squeezed towards a line)
    inside groups, with their columns equilibrated, with the known part's offsets and with ``G``:
    each pattern's operators, condition, offsets and ``G`` are bit for bit those it gets fitted on
    its own, and the refused ones keep the normal path's answers."""
    base, _, _ = _patterns("dtm", "dtm4")
    rng = np.random.default_rng(7)
    offsets = np.concatenate([base.offsets] * 10)[:count] * rng.uniform(0.9, 1.1, (count, 1, 2))
    mask = np.concatenate([base.mask] * 10)[:count]
    if count > 1:
        offsets[count // 2] = np.where(mask[count // 2, :, None] > 0, 0.5, 0.0)  # C singular
        offsets[-1] = offsets[-1] @ np.array([[1.0, 1.0], [0.0, 1e-2]])  # past NORMAL_CONDITION
    sources = rng.standard_normal((count, base.basis.known.shape[-1]))
    columns = rng.uniform(0.5, 2.0, (count, base.basis.n_free))
    block = dataclasses.replace(base, offsets=offsets, mask=mask, columns=columns, local_solve="compiled")

    def fit(rows, per_node: bool):
        sub = block.rows(rows)
        return compiled_fit.compiled_least_squares_patterns(
            sub, True, least_squares_patterns, sources=sources[rows] if per_node else None
        )

    for per_node in (True, False):
        together = fit(np.arange(count), per_node)
        alone = [fit(np.array([n]), per_node) for n in range(count)]
        for part, got in enumerate(together):
            assert np.array_equal(got, np.concatenate([a[part] for a in alone]))
        ops, cond, known = least_squares_patterns(dataclasses.replace(block, local_solve="normal"), True)
        if per_node:
            known = known_offset(known, block.basis.known, slice(None), sources)
        assert _relative(together[0], ops) <= 1e-12 and _relative(together[2], known) <= 1e-12
        assert np.allclose(together[1], cond, rtol=1e-12, atol=0)
    refused = together[1] >= NORMAL_CONDITION
    assert refused.sum() == (2 if count > 1 else 0) and np.isinf(together[1]).sum() == 0


@needs_numba
@pytest.mark.slow
def test_the_kernel_compiled_for_one_pattern_at_a_time_gives_the_grouped_kernels_values():
    """``compiled_kernel(1)`` (the comparison perf_scattered times, compiled once a process): the default
    kernel's operators, conditions and offsets on 19 patterns to 1e-13, and not the cached kernel."""
    base, _, _ = _patterns("dtm", "dtm4")
    rng = np.random.default_rng(8)
    offsets = np.concatenate([base.offsets] * 10)[:19] * rng.uniform(0.9, 1.1, (19, 1, 2))
    mask = np.concatenate([base.mask] * 10)[:19]
    block = dataclasses.replace(base, offsets=offsets, mask=mask, local_solve="compiled")
    sources = rng.standard_normal((19, base.basis.known.shape[-1]))
    grouped = compiled_fit.compiled_least_squares_patterns(block, True, least_squares_patterns, sources=sources)
    single = compiled_fit.compiled_kernel(1)
    assert single is not compiled_fit.compiled_kernel()
    real = compiled_fit.compiled_kernel
    try:
        compiled_fit.compiled_kernel = lambda: single
        alone = compiled_fit.compiled_least_squares_patterns(block, True, least_squares_patterns, sources=sources)
    finally:
        compiled_fit.compiled_kernel = real
    for got, expected in zip(alone, grouped, strict=True):
        assert _relative(got, expected) <= 1e-13


def _loaded_plate() -> str:
    """The plate (two fields) with body forces: a known part in both equations."""
    text = (resources.files("dtmgen.scenes") / "plate.toml").read_text()
    loaded = text.replace('diff(v, x, y) = 0"', 'diff(v, x, y) = x*y - 1"').replace(
        'diff(v, y, 2) = 0"', 'diff(v, y, 2) = sin(x) + y^2"'
    )
    assert loaded.count('= 0"') == text.count('= 0"') - 2  # both equations loaded
    return loaded.replace('name = "plate"', 'name = "loaded_plate"')


@needs_numba
@pytest.mark.parametrize(("name", "method", "order", "spacing"), [
    ("poisson2d", "dtm4", 4, 0.08), ("poisson2d", "ssph", 4, 0.08),
    ("plate", "dtm4", 3, 0.1), ("plate", "ssph", 2, 0.1), ("loaded plate", "dtm4", 3, 0.1),
])  # fmt: skip
def test_a_scattered_solve_by_the_compiled_fit_has_the_normal_equations_matrix(
    name, method, order, spacing, monkeypatch
):
    """poisson2d (one field, a source) and the plate (two, rows per neighbour and field; unloaded and
    with body forces) on jittered nodes (no shared patterns): the global matrix and right-hand side
    by ``compiled`` are those by ``normal`` to 1e-12 of their largest entries, every pattern fitted
    by the compiled kernel, which applies a known part itself (offsets, no ``G``)."""
    kernel, fitted, modes = compiled_fit.compiled_kernel(), [], set()

    def counted(off, *args):
        fitted.append(len(off))
        modes.add(args[8])  # the known part: 0 none, 1 G, 2 the nodes' offsets
        return kernel(off, *args)

    monkeypatch.setattr(compiled_fit, "_compiled", counted)
    scene = load_scene(name) if name != "loaded plate" else scene_from_toml(_loaded_plate())
    nodes = jittered_grid(scene, spacing, 0.2)
    runs = {}
    for how in ("normal", "compiled"):
        options = SolveOptions(method=method, order=order, local_solve=how)
        runs[how] = discretise(scene, setup=prepare(scene, options, nodes=nodes))
    normal, compiled = runs["normal"], runs["compiled"]
    assert abs(compiled.matrix - normal.matrix).max() <= 1e-12 * abs(normal.matrix).max()
    assert np.abs(compiled.rhs - normal.rhs).max() <= 1e-12 * np.abs(normal.rhs).max()
    assert np.allclose(compiled.fits.condition, normal.fits.condition, rtol=1e-12, atol=0)
    assert sum(fitted) == len(compiled.fits.pattern) == nodes.count
    has_known = bool(normal.fits.offset.any())
    assert has_known == (method == "dtm4" and name != "plate") and modes == ({2} if has_known else {0})
    if has_known:
        assert _relative(compiled.fits.offset, normal.fits.offset) <= 1e-12


def test_without_numba_the_compiled_solve_is_refused_naming_the_install(monkeypatch):
    real = compiled_fit.importlib.util.find_spec
    monkeypatch.setattr("importlib.util.find_spec", lambda name, *a: None if name == "numba" else real(name, *a))
    with pytest.raises(OptionError, match=r"local_solve 'compiled' needs numba.*pip install numba"):
        SolveOptions(local_solve="compiled")
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba then raises ImportError
    monkeypatch.setattr(compiled_fit, "_compiled", None)
    with pytest.raises(OptionError, match=r"pip install numba"):
        compiled_fit.compiled_kernel()


def test_importing_dtmgen_and_solving_by_the_default_does_not_import_numba():
    code = (
        "import sys, dtmgen; from dtmgen.runtime.methods import compiled_fit; "
        "from dtmgen.runtime.solver import prepare, discretise; from dtmgen.scene import load_scene; "
        "s = load_scene('poisson2d'); discretise(s, setup=prepare(s, dtmgen.SolveOptions(order=2, spacing=0.2))); "
        "print('numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@needs_numba
@pytest.mark.parametrize("width", [20, 32, 33, 64])
def test_the_compiled_fit_pads_any_support_width_to_whole_vector_passes(width):
    """The kernel's loops run over the neighbours padded to a multiple of LANES with zero weights:
    supports cut to ``width`` neighbours (below, at and just past a multiple) or padded past the
    pattern's own, the operators and G those of ``normal``, and the padding slots' operators zero."""
    patterns, _, _ = _patterns("dtm", "dtm4")
    m = patterns.offsets.shape[1]
    offsets = np.zeros((patterns.count, max(m, width), 2))
    mask = np.zeros((patterns.count, max(m, width)))
    offsets[:, :m], mask[:, :m] = patterns.offsets, patterns.mask
    block = dataclasses.replace(patterns, offsets=offsets[:, :width], mask=mask[:, :width])
    (ops, cond, G), (c_ops, c_cond, c_G) = _both(block, True)
    assert ops.shape[2] == width and _relative(c_ops, ops) <= 1e-12 and _relative(c_G, G) <= 1e-12
    assert np.allclose(c_cond, cond, rtol=1e-12, atol=0)
    assert not c_ops.transpose(0, 2, 1, 3)[block.mask == 0].any()  # no weight on a padding slot
