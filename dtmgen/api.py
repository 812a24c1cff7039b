"""The library front door: scene -> transform -> expansion -> generated module, and the solve."""

from __future__ import annotations

from .codegen.cache import as_scene, cached_module, generate, local_expansion, write_module

__all__ = ["as_scene", "cached_module", "generate", "local_expansion", "write_module"]
