"""Render a scene's compiled module (the template ``scene.py.j2``): what a solve reads of a scene,
written once per scene so that no later process needs SymPy for it.

It holds the validated scene's names, derivative orders and conditions in force on each part, and
its data expressions as numpy functions: the exact solution (the L2 error of Eq. 5.4) and the
Dirichlet values of each part (the corner check of :func:`dtmgen.drivers.estimate.corner_jumps`).
The expressions are the parsed, checked ones (the eval-free reader of
:mod:`dtmgen.scene.expressions`), printed by SymPy's numpy printer, the printer SymPy's
``lambdify`` uses: the same operations in the same order, so the same doubles (the exact solution's
repeated subexpressions computed once, as whole units: :mod:`.shared`).
"""

from __future__ import annotations

import hashlib
import json
import re
from functools import lru_cache

import sympy as sp
from sympy.printing.codeprinter import PrintMethodNotImplementedError
from sympy.printing.numpy import NumPyPrinter

from .._version import __version__
from ..scene.model import Scene
from .hashing import generator_fingerprint, scene_hash
from .seal import seal
from .shared import SharedNames, shared_columns
from .template import compiled_template, template_text

SCENE_TEMPLATE = "scene.py.j2"


def scene_module_key(scene: Scene) -> str:
    """Cache key of a scene's compiled module: the normalised scene, the template, the version and
    the generator's source fingerprint."""
    return scene_module_key_of(scene_hash(scene))


@lru_cache(maxsize=256)
def scene_module_key_of(digest: str) -> str:
    request = {
        "scene": digest,
        "template": hashlib.sha256(template_text(SCENE_TEMPLATE).encode()).hexdigest(),
        "version": __version__,
        "generator": generator_fingerprint(),
    }
    return hashlib.sha256(json.dumps(request, sort_keys=True).encode()).hexdigest()


def scene_module_filename(scene_name: str, key: str) -> str:
    return f"{scene_name}_scene_{key[:16]}.py"


class _DataPrinter(NumPyPrinter):
    """SymPy's numpy printer (lambdify's, fully qualified) with the modules under names no user
    name can take (every user name starts with a letter): ``_numpy.sin``, ``_builtins.sum``."""

    def _module_format(self, fqn: str, register: bool = True) -> str:
        text = super()._module_format(fqn, register)
        return "_" + text if text.startswith(("numpy.", "builtins.")) else text


class _SharedDataPrinter(SharedNames, _DataPrinter):
    """The data printer with shared subexpressions printed by name (:mod:`.shared`)."""


_BUILTINS = re.compile(r"(?<![\w.])builtins\.")  # the printer writes builtins.sum itself
_SETTINGS = {"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": False}


def data_expression(expr: sp.Expr) -> str:
    """Numpy source of a data expression, as lambdify would print it; a function numpy does not
    have raises :class:`~sympy.printing.codeprinter.PrintMethodNotImplementedError`."""
    return _data_text(_DataPrinter(_SETTINGS), expr)


def _data_text(printer: NumPyPrinter, expr: sp.Expr) -> str:
    return _BUILTINS.sub("_builtins.", printer.doprint(sp.sympify(expr)))


def shared_data(exprs: list[sp.Expr]) -> tuple[list[tuple[str, str]], list[str]]:
    """The data expressions with each repeated subexpression computed once (``_t0 =
    _numpy.arctan2(y, x)``): ``(temporaries, texts)``, every value the double of the expression
    printed alone (:func:`~dtmgen.codegen.shared.shared_columns`)."""
    return shared_columns(exprs, make_printer=lambda: _SharedDataPrinter(_SETTINGS), text=_data_text)


def render_scene(scene: Scene) -> str:
    """The sealed text of the scene's compiled module (same scene, same bytes)."""
    return seal(compiled_template(SCENE_TEMPLATE).render(**_context(scene)))


def _literal(items) -> str:
    """A Python tuple literal of plain values (names, numbers, nested tuples)."""
    items = tuple(items)
    return repr(items)


def _context(scene: Scene) -> dict:
    parts = scene.domain.parts
    index = {id(bc): i for i, bc in enumerate(scene.boundary)}
    conditions = {part: tuple(index[id(bc)] for bc in scene.conditions_on(part)) for part in parts}
    exact, reason, temporaries = None, "", []
    if scene.exact and len(scene.exact) == len(scene.fields):
        try:
            temporaries, printed = shared_data([scene.substitute_parameters(scene.exact[f]) for f in scene.fields])
            exact = "(" + ", ".join(printed) + ",)"
        except PrintMethodNotImplementedError as exc:
            reason = str(exc).splitlines()[0]
    functions: dict[str, str] = {}  # printed body -> function name
    dirichlet = {}
    for part in parts:
        entries = []
        for bc in scene.conditions_on(part):
            if bc.kind != "dirichlet":
                continue
            eq = bc.equations[0]
            field = scene.fields.index(eq.lhs)
            try:
                body = data_expression(scene.substitute_parameters(eq.rhs))
            except PrintMethodNotImplementedError:
                entries.append(f"({field}, None)")
                continue
            name = functions.setdefault(body, f"_dirichlet_{len(functions)}")
            entries.append(f"({field}, {name})")
        dirichlet[part] = "(" + "".join(f"{e}, " for e in entries).rstrip() + ")"
    bodies = [body for body in functions] + ([exact, *(v for _, v in temporaries)] if exact else [])
    return {
        "scene_name": scene.name,
        "scene_hash": scene_hash(scene),
        "version": __version__,
        "coordinates": _literal(c.name for c in scene.coordinates),
        "fields": _literal(scene.field_names),
        "field_orders": _literal(int(q) for q in scene.field_orders),
        "conditions_needed": _literal(int(q) for q in scene.conditions_needed),
        "parts": _literal(parts),
        "boundary": [repr((tuple(bc.parts), bc.kind, bc.label)) for bc in scene.boundary],
        "conditions": [(part, _literal(conditions[part])) for part in parts],
        "arguments": ", ".join(c.name for c in scene.coordinates),
        "exact": exact,
        "exact_temporaries": temporaries,
        "exact_reason": reason,
        "dirichlet_functions": [(name, body) for body, name in functions.items()],
        "dirichlet": list(dirichlet.items()),
        "builtins": any("_builtins." in body for body in bodies),
    }
