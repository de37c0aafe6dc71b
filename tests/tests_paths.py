"""Paths shared by tests (importable without conftest fixtures)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs"
