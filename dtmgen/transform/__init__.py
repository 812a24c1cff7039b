"""Transform: the DTM theorems of §4.2.4 applied to a scene's equations (second pipeline stage)."""

from .engine import BoundaryEquation, SceneTransform, transform, transform_boundary_general
from .multiindex import exponents_of_degree, graded_exponents
from .relations import Coef, Relation, SourceCoef, TransformedEquation, index_symbols
from .taylor import node_symbols, taylor_coefficient
from .terms import FieldFactor, Term, decompose

__all__ = [
    "BoundaryEquation",
    "Coef",
    "FieldFactor",
    "Relation",
    "SceneTransform",
    "SourceCoef",
    "Term",
    "TransformedEquation",
    "decompose",
    "exponents_of_degree",
    "graded_exponents",
    "index_symbols",
    "node_symbols",
    "taylor_coefficient",
    "transform",
    "transform_boundary_general",
]
