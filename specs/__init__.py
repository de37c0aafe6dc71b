"""Shipped specs (installed as the package data ``mrm_codegen.specs``)."""
