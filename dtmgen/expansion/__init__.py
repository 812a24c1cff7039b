"""Expansion: truncation and the reduced local basis (third pipeline stage)."""

from .reduction import FAMILIES, BoundaryBlock, LocalExpansion, expand

__all__ = ["FAMILIES", "BoundaryBlock", "LocalExpansion", "expand"]
