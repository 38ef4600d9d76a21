"""Exceptions raised by the core. The add-on turns them into operator reports."""


class VisibilityError(Exception):
    """Base class: every error the core raises on purpose."""


class SceneError(VisibilityError):
    """The scene cannot be used as given (NaN coordinates, no faces, ...)."""


class UnsupportedLight(VisibilityError):
    """A light that cannot be integrated exactly (spread below 180 degrees, unknown shape)."""


class Cancelled(VisibilityError):
    """The caller's progress callback asked to stop."""
