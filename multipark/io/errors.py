"""The one error type for bad input: a one-line message naming file, scene and field."""

from __future__ import annotations


class InputError(ValueError):
    """Bad input (file, scene or argument); the CLI prints ``str(err)`` and exits 2."""

    def __init__(self, reason: str, *, file: str | None = None, scene: str | None = None,
                 field: str | None = None):
        self.reason = reason
        self.file = file
        self.scene = scene
        self.field = field
        super().__init__(self._format())

    def _format(self) -> str:
        where = []
        if self.file:
            where.append(str(self.file))
        if self.scene is not None:
            where.append(f"scene {self.scene!r}")
        if self.field:
            where.append(f"field {self.field!r}")
        text = ": ".join(where + [self.reason]) if where else self.reason
        return " ".join(text.split())  # one line, whatever the reason held

    def located(self, *, file: str | None = None, scene: str | None = None) -> InputError:
        """A copy with the file and/or scene filled in where they were unknown."""
        return InputError(self.reason, file=self.file or file,
                          scene=self.scene if self.scene is not None else scene, field=self.field)
