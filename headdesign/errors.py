"""Error classes.

Every mistake in an input file is reported as one line naming the file, the field and the
reason (``bbcpd.toml: catalogue.camera.mass_kg: must be > 0, got -0.1``). The CLI maps
:class:`InputError` and its subclasses to exit code 2.
"""

from __future__ import annotations

from pathlib import Path


class HeadDesignError(Exception):
    """Root of every error raised on purpose by headdesign."""


class InputError(HeadDesignError):
    """Bad input: a file, a field of it, and why it is wrong.

    Attributes:
        file: The file the value came from (``"<memory>"`` when it was built in code).
        field: Dotted path of the field, e.g. ``catalogue.camera.mass_kg``.
        reason: What is wrong, in words a user can act on.
    """

    def __init__(self, file: str | Path | None, field: str, reason: str):
        self.file = str(file) if file is not None else "<memory>"
        self.field = field
        self.reason = reason
        super().__init__(f"{self.file}: {field}: {reason}" if field else f"{self.file}: {reason}")


class DesignError(InputError):
    """A design file is malformed or describes a physically impossible head."""


class InertiaError(DesignError):
    """A mass or inertia tensor is not physically valid."""


class StudyError(InputError):
    """A study file, trajectory or URDF given to a study is malformed."""


class OutputError(InputError):
    """An output cannot be written where it was asked for (a folder in the way, no permission,
    a full disk): the path given is the bad input."""
