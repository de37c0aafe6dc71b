"""Text shapes of the C files: templates under ``templates/`` and the comment and line helpers."""

from __future__ import annotations

import re
import textwrap
from collections.abc import Mapping, Sequence
from importlib import resources

from mrm_codegen.backends.printing import ascii_text


def render(template: str, values: Mapping[str, str]) -> str:
    """``templates/<template>`` with every ``@KEY@`` replaced by ``values[KEY]`` (all keys must be used)."""
    text = resources.files("mrm_codegen.backends.c").joinpath("templates", template).read_text(encoding="utf-8")
    for key, value in values.items():
        if f"@{key}@" not in text:
            raise ValueError(f"{template}: no @{key}@")
        text = text.replace(f"@{key}@", value)
    left = re.findall(r"@[A-Z_]+@", text)
    if left:
        raise ValueError(f"{template}: no value for {sorted(set(left))}")
    return text


def wrap_comment(texts: Sequence[str], width: int = 104) -> list[str]:
    out: list[str] = []
    for t in texts:
        out += textwrap.wrap(ascii_text(t), width, initial_indent=" * ", subsequent_indent=" *   ",
                             break_on_hyphens=False)
    return out


def chunks(items: Sequence[str], per_line: int, indent: str) -> list[str]:
    return [indent + ", ".join(items[k:k + per_line]) + ("," if k + per_line < len(items) else "")
            for k in range(0, len(items), per_line)]
