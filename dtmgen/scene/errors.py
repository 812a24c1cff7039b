"""The one error type a user sees for a bad scene."""

from __future__ import annotations


class SceneError(ValueError):
    """A scene (file or Python object) that dtmgen refuses.

    The message names where the problem is (file and key), quotes the offending text
    and says what to do instead. Nothing is generated or written when it is raised.
    """

    def __init__(self, message: str, *, where: str | None = None, text: str | None = None):
        self.where = where
        self.text = text
        parts = []
        if where:
            parts.append(f"{where}:")
        parts.append(message)
        if text is not None:
            shown = text if len(text) <= 200 else text[:200] + "..."
            parts.append(f"(in {shown!r})")
        super().__init__(" ".join(parts))
