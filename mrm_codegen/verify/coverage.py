"""Which generated code a ``verify`` report speaks for: the ``generate`` output named by ``--generated``
(default ``generated/``), covered only when its manifest was made from the same spec and every file it lists
is unchanged — otherwise the report says "not covered" and why."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from mrm_codegen import output
from mrm_codegen.errors import UserError

#: the generate output a report speaks for unless ``--generated`` names another (``generate``'s default --out)
DEFAULT_GENERATED = Path("generated")


def _read_manifest(manifest: Path) -> tuple[bytes, dict[str, Any]]:
    """The bytes and the document of a ``generate`` manifest; ValueError saying why it is not one."""
    try:
        raw = manifest.read_bytes()
    except OSError as exc:
        raise ValueError(f"{manifest}: {exc.strerror or 'cannot be read'}") from None
    try:
        doc = json.loads(raw)
    except ValueError:
        raise ValueError(f"{manifest}: not JSON") from None
    if not (isinstance(doc, dict) and isinstance(doc.get("files"), dict) and isinstance(doc.get("spec"), dict)):
        raise ValueError(f"{manifest}: not a manifest of `mrm-codegen generate` (no spec and files entries)")
    return raw, doc


def _changed_file(folder: Path, shown: Path, files: dict[str, Any]) -> str | None:
    """The first file the manifest lists that is missing from ``folder`` or differs from its sha256
    (named under ``shown``, the folder as the report records it)."""
    for name in sorted(files):
        try:
            data = (folder / name).read_bytes()
        except OSError:
            return f"{shown / name} is missing"
        if hashlib.sha256(data).hexdigest() != files[name]:
            return f"{shown / name} differs from its manifest"
    return None


def check_generated(folder: str) -> Path:
    """``--generated DIR`` before any work: DIR must hold a ``generate`` manifest (UserError naming the
    option otherwise); whether it was made from this spec is a result of the report, not an error."""
    path = Path(folder)
    if not path.is_dir():
        raise UserError(f"--generated = {folder!r}: expected a folder written by `mrm-codegen generate` "
                        f"({'not a folder' if path.exists() else 'no such folder'})")
    try:
        _read_manifest(path / "manifest.json")
    except ValueError as exc:
        raise UserError(f"--generated = {folder!r}: expected a folder written by `mrm-codegen generate` ({exc})"
                        ) from None
    return path


def generated_files(spec_sha: str, folder: Path = DEFAULT_GENERATED) -> dict[str, Any]:
    """The generated files this report speaks for: those of ``folder/manifest.json`` if it was made from
    the same spec (same sha256) and every file it lists is in ``folder`` with its sha256, else none (the
    note says why). Paths are recorded as :func:`output.shown_path` gives them (relative to the working
    folder when inside it), so that the report is the same on every machine."""
    manifest = folder / "manifest.json"
    shown = Path(output.shown_path(folder))
    try:
        raw, doc = _read_manifest(manifest)
    except ValueError as exc:
        note = str(exc).replace(str(manifest), str(shown / "manifest.json")) if manifest.is_file() else \
            f"no {shown / 'manifest.json'}"
        return {"manifest": None, "manifest_sha256": None, "files": None, "note": note}
    sha = hashlib.sha256(raw).hexdigest()
    made_for = doc["spec"].get("sha256")
    entry = str(shown / "manifest.json")
    if made_for != spec_sha:
        return {"manifest": entry, "manifest_sha256": sha, "files": None,
                "note": f"{entry} was generated from another spec (sha256 {made_for})"}
    changed = _changed_file(folder, shown, doc["files"])
    if changed is not None:
        return {"manifest": entry, "manifest_sha256": sha, "files": None, "note": changed}
    return {"manifest": entry, "manifest_sha256": sha, "files": doc["files"],
            "note": "generated from this spec"}
