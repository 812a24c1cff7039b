"""dtmgen: symbolic-to-numeric code generation for DTM-based meshless PDE solvers.

Pipeline: scene (what the user writes) -> transform (DTM theorems, §4.2.4) -> expansion
(truncation, reduced basis) -> codegen (jinja2 templates) -> runtime.
"""

from ._version import __version__
from .api import cached_module, generate, local_expansion, write_module
from .runtime import solve
from .scene import NORMALS, Box, Scene, SceneError, boundary_equations, dirichlet, load_scene
from .transform import transform

__all__ = [
    "NORMALS",
    "Box",
    "Scene",
    "SceneError",
    "__version__",
    "boundary_equations",
    "cached_module",
    "dirichlet",
    "generate",
    "load_scene",
    "local_expansion",
    "solve",
    "transform",
    "write_module",
]
