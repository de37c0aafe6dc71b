"""Text shapes of the C files: templates under ``templates/`` and the comment and line helpers."""

from __future__ import annotations

import re
import textwrap
from collections.abc import Mapping, Sequence
from importlib import resources

from mrm_codegen.backends.printing import ascii_text

#: ``@KEY@``: upper-case letters, digits and ``_``; ``$@`` of make does not match
_KEY = re.compile(r"(?m)^@([A-Z][A-Z0-9_]*)@\n|@([A-Z][A-Z0-9_]*)@")


def render(template: str, values: Mapping[str, str | Sequence[str]]) -> str:
    """``templates/<template>`` with every ``@KEY@`` replaced by ``values[KEY]``.

    A string value replaces the key where it stands; a sequence of lines replaces the key's whole line
    (the key alone on it), so an empty sequence removes the line. Every key of the template needs a value
    and every value a key (a renamed key fails here, not as text in a generated file). One pass: values
    are never searched for keys."""
    text = resources.files("mrm_codegen.backends.c").joinpath("templates", template).read_text(encoding="utf-8")
    keys = {a or b for a, b in _KEY.findall(text)}
    if keys - values.keys():
        raise ValueError(f"{template}: no value for {sorted(keys - values.keys())}")
    if values.keys() - keys:
        raise ValueError(f"{template}: no @{sorted(values.keys() - keys)[0]}@")

    def value(m: re.Match[str]) -> str:
        v = values[m.group(1) or m.group(2)]
        if isinstance(v, str):
            return v + ("\n" if m.group(1) else "")
        if m.group(2):
            raise ValueError(f"{template}: @{m.group(2)}@ takes lines, so it must stand alone on its line")
        return "".join(line + "\n" for line in v)
    return _KEY.sub(value, text)


def render_lines(template: str, values: Mapping[str, str | Sequence[str]]) -> list[str]:
    """:func:`render` as lines (the file's last newline ends the last line)."""
    return render(template, values).removesuffix("\n").split("\n")


def wrap_comment(texts: Sequence[str], width: int = 104) -> list[str]:
    out: list[str] = []
    for t in texts:
        out += textwrap.wrap(ascii_text(t), width, initial_indent=" * ", subsequent_indent=" *   ",
                             break_on_hyphens=False)
    return out


def chunks(items: Sequence[str], per_line: int, indent: str) -> list[str]:
    return [indent + ", ".join(items[k:k + per_line]) + ("," if k + per_line < len(items) else "")
            for k in range(0, len(items), per_line)]
