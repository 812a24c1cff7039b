"""Scene: what the user writes. First stage of the pipeline (scene -> transform -> expansion -> codegen)."""

from .domains import Box, Difference, Disk, Domain
from .errors import SceneError
from .expressions import Namespace, parse_equation, parse_expression
from .loader import load_scene, resolve_scene_path, scene_from_toml, shipped_scene_names
from .model import NORMALS, BoundaryCondition, Scene, boundary_equations, dirichlet

__all__ = [
    "NORMALS",
    "Box",
    "BoundaryCondition",
    "Difference",
    "Disk",
    "Domain",
    "Namespace",
    "Scene",
    "SceneError",
    "boundary_equations",
    "dirichlet",
    "load_scene",
    "parse_equation",
    "parse_expression",
    "resolve_scene_path",
    "scene_from_toml",
    "shipped_scene_names",
]
