"""One error type for bad user input, so the CLI can print one line instead of a traceback."""
from __future__ import annotations


class InputError(ValueError):
    """Bad input: names the file (or source) and the field that is wrong.

    ``str(err)`` is a single line, ``"<source>: <field>: <message>"``, ready for the CLI.
    """

    def __init__(self, source: str | None, field: str | None, message: str):
        self.source = str(source) if source is not None else None
        self.field = field
        self.message = " ".join(str(message).split())  # one line, always
        parts = [p for p in (self.source, self.field) if p]
        super().__init__(": ".join(parts + [self.message]))
