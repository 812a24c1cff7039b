"""Stable hashes of scenes and of generation requests (cache keys, module headers)."""

from __future__ import annotations

import hashlib
import json

import sympy as sp

from .._version import __version__
from ..scene.model import Scene


def normalised_scene(scene: Scene) -> dict:
    """A canonical, JSON-able description of everything a scene means (not its origin)."""
    return {
        "name": scene.name,
        "coordinates": [c.name for c in scene.coordinates],
        "fields": list(scene.field_names),
        "parameters": {p.name: str(v) for p, v in sorted(scene.parameters.items(), key=lambda kv: kv[0].name)},
        "equations": [sp.srepr(e) for e in scene.equations],
        "domain": [[str(a), str(b)] for a, b in scene.domain.bounds],
        "boundary": [
            {
                "parts": list(bc.parts),
                "kind": bc.kind,
                "equations": [sp.srepr(e) for e in bc.equations],
            }
            for bc in scene.boundary
        ],
        "exact": {f.func.__name__: sp.srepr(v) for f, v in scene.exact.items()},
    }


def scene_hash(scene: Scene) -> str:
    text = json.dumps(normalised_scene(scene), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def request_key(scene: Scene, family: str, order: int, terms: int | None, template_text: str) -> str:
    """Cache key: the normalised scene, the options, the template text and the version."""
    payload = json.dumps(
        {
            "scene": scene_hash(scene),
            "family": family,
            "order": order,
            "terms": terms,
            "template": hashlib.sha256(template_text.encode()).hexdigest(),
            "version": __version__,
        },
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()
