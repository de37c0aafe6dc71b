"""The one way the bench scripts write their generated section into a doc: the text from the ``start`` marker
to the ``end`` marker (both part of ``section``) is replaced; a doc without the marker is an error."""

from __future__ import annotations

import re
from pathlib import Path


def write_section(doc: Path, start: str, end: str, section: str) -> None:
    text = doc.read_text()
    if start not in text:
        raise SystemExit(f"{doc}: no {start} marker")
    doc.write_text(re.sub(re.escape(start) + ".*?" + re.escape(end), lambda _: section, text, flags=re.S))
