"""Errors and warnings a user can cause with a scene file."""

from __future__ import annotations


class SceneError(ValueError):
    """A scene that cannot be simulated; the message names the file, the field and the fix.

    Parameters
    ----------
    message : str
        What is wrong and what is allowed.
    field : str, optional
        Dotted path of the offending key, e.g. ``Grid.CellDim``.
    source : str, optional
        File the scene came from.
    """

    def __init__(self, message: str, field: str | None = None, source: str | None = None):
        self.field = field
        self.source = source
        where = ": ".join(p for p in (source, field) if p)
        super().__init__(f"{where}: {message}" if where else message)


class SceneWarning(UserWarning):
    """Something in a scene that is ignored or adjusted (unknown key, unresolved object)."""
