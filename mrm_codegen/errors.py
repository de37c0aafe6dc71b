"""User-facing errors: one line, the field path, the offending value and what was expected."""

from __future__ import annotations


class UserError(Exception):
    """An error caused by user input (spec, CLI arguments, output folder). Exit code 2, no traceback."""

    exit_code = 2


class SpecError(UserError):
    """A spec field is missing, unknown, of the wrong type, or outside its physical range.

    ``source`` is what the message starts with: the spec file as given, ``reference.toml (shipped
    default)``, or ``--spec`` for a bad option value; required, so no error can name a generic "spec"."""

    def __init__(self, path: str, value: object, expected: str, source: str) -> None:
        self.path = path
        self.value = value
        self.expected = expected
        self.source = source
        shown = _short_repr(value)
        super().__init__(f"{source}: {path} = {shown}: expected {expected}")


def _short_repr(value: object, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
