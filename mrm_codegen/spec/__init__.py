"""Spec: the TOML description of one modular manipulator and its controller."""

from mrm_codegen.spec.loader import load_spec, parse_spec, shipped_spec_path, spec_sha256
from mrm_codegen.spec.schema import Spec

__all__ = ["Spec", "load_spec", "parse_spec", "shipped_spec_path", "spec_sha256"]
