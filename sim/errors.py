"""Every error the engine raises: one base, `ContourTeachError`, with a typed subclass per kind of failure.

Messages are in the engine's terms (fields, millimetres, limits); which HTTP status or exit code a
failure becomes is decided by the caller (`app/`), never here.
"""


class ContourTeachError(Exception):
    """Base of every error raised by `sim`: catch this to handle any engine failure."""


class ConfigError(ContourTeachError, ValueError):
    """A parameter outside its allowed range; the message names the field and the range."""

    def __init__(self, field_name: str, message: str):
        super().__init__(f"{field_name}: {message}")
        self.field = field_name
        self.message = message


class UnreachableError(ContourTeachError, ValueError):
    """A pose the arm cannot take; the message says which limit and by how much."""


class SettleTimeout(ContourTeachError, RuntimeError):
    """The arm did not come to rest within the configured time."""


class TeachFault(ContourTeachError, RuntimeError):
    """The session stopped itself: `kind` is clearance, unreachable, max_steps or settle."""

    def __init__(self, kind: str, message: str):
        super().__init__(f"{kind}: {message}")
        self.kind = kind
        self.message = message


class PlaybackError(ContourTeachError, ValueError):
    """A document that cannot be played back; the message says why."""


class MeshError(ContourTeachError, ValueError):
    """A user mesh the engine refuses; `message` says what is wrong with it and how to fix it."""

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message


class MeshTooLarge(MeshError):
    """The mesh file is bigger than the byte limit it was given."""


class MeshFormatUnsupported(MeshError):
    """Not a file type the engine reads: an unknown type, an archive, or content of another container."""


class MeshInvalid(MeshError):
    """A file of a supported type whose content is no usable part (empty, broken, too many faces, wrong size, flat)."""


class PartOutOfReach(MeshError):
    """A part placed so that some of its footprint is outside the annulus the arm can reach."""
