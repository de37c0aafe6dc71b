"""The shipped specs, as package data, so that ``importlib.resources`` finds them in a wheel and in a checkout.

The files here are links to the repository's top-level ``specs/`` (the one copy that is edited and that
users pass as ``--spec specs/...``); building the wheel copies their content.
"""
