"""Compile generated C and call it from Python (tests, verification, simulation, benchmarks).

- :func:`compile_shared` — ``cc -O2 -fPIC -shared`` into a cache folder keyed by the content hash, so
  a simulation sweep or a test session compiles each distinct source once.
- :func:`cached_text` — text an emitter builds (C source), kept in the same cache folder under a hash of
  what it was built from and of this package's sources, so a new process skips rebuilding it.
- :class:`GeneratedC` — loads such a library with ctypes and exposes each IR function's
  ``<prefix><name>_eval`` entry point as a NumPy-in/NumPy-out call, looping over a leading batch dimension.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from importlib import metadata, resources

import numpy as np

from mrm_codegen.options import Precision
from mrm_codegen.symbolic.ir import Function


def cache_root() -> pathlib.Path:
    """The cache folder: ``$MRM_CODEGEN_CACHE``, else ``$XDG_CACHE_HOME/mrm-codegen``, else ``~/.cache/mrm-codegen``
    (what is in it: :mod:`mrm_codegen.backends.cache_folder`)."""
    root = os.environ.get("MRM_CODEGEN_CACHE")
    if root:
        return pathlib.Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = pathlib.Path(xdg) if xdg else pathlib.Path.home() / ".cache"
    return base / "mrm-codegen"


def sources_digest(root: pathlib.Path) -> str:
    """sha256 of the names and contents of every ``.py`` file under ``root``."""
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def _digest_now() -> str:
    h = hashlib.sha256(sources_digest(pathlib.Path(str(resources.files("mrm_codegen")))).encode())
    for dist in ("sympy", "python-flint", "casadi", "numpy", "mpmath"):  # what the cached texts are computed with
        h.update(f"\0{dist}={metadata.version(dist)}".encode())
    h.update(f"\0python={sys.version}".encode())
    return h.hexdigest()


#: the package's sources (:func:`sources_digest`) and the versions of the libraries and the interpreter that
#: compute what is cached: a cached text is only reused by the code that built it. Taken when this module is
#: imported, so a long-lived process whose sources are edited under it keeps its own digest.
_DIGEST = _digest_now()


def package_digest() -> str:
    """The digest a cached text's key includes (:data:`_DIGEST`)."""
    return _DIGEST


@contextlib.contextmanager
def entry_lock(folder: pathlib.Path, entry: str) -> Iterator[None]:
    """Hold the lock ``folder/locks/<entry>.lock`` (an exclusive ``flock``, released when the process ends, so a
    killed builder never leaves it held): a second process building the same entry waits for the first and then
    finds its result instead of repeating the build. Without a lockable folder (read-only, no ``fcntl``) the build
    just runs: the atomic writes keep every entry whole either way."""
    try:
        import fcntl

        (folder / "locks").mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / "locks" / f"{entry}.lock", os.O_RDWR | os.O_CREAT, 0o644)
    except (ImportError, OSError):
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock


def _read_text_entry(path: pathlib.Path) -> str | None:
    """The text of a cache entry whose first line is the sha256 of the rest, None if absent or not whole."""
    try:
        head, _, text = path.read_text(encoding="utf-8").partition("\n")
    except (OSError, UnicodeDecodeError):
        return None
    return text if head == "sha256:" + hashlib.sha256(text.encode()).hexdigest() else None


def cached_text(kind: str, key: str, build: Callable[[], str]) -> str:
    """``build()``, kept in the cache folder (:func:`compile_shared`'s) under a hash of ``kind``, ``key``
    (what the text depends on, e.g. a structure's repr) and :func:`package_digest`. An entry records the
    sha256 of its text and is rebuilt when that does not match (a truncated or foreign file is never used);
    writes are atomic. An unwritable cache folder only costs the rebuild."""
    digest = hashlib.sha256(f"{kind}\0{key}\0{package_digest()}".encode()).hexdigest()[:32]
    path = cache_root() / "text" / f"{kind}-{digest}.txt"
    found = _read_text_entry(path)
    if found is not None:
        return found
    with entry_lock(path.parent.parent, path.name):
        found = _read_text_entry(path)  # another process may have built it while this one waited
        if found is not None:
            return found
        text = build()
        _write_text_entry(path, text)
    return text


def _write_text_entry(path: pathlib.Path, text: str) -> None:
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write("sha256:" + hashlib.sha256(text.encode()).hexdigest() + "\n" + text)
        os.replace(tmp, path)
        tmp = None
    except OSError:
        pass
    finally:
        if tmp is not None:  # the write or the move failed or was interrupted: no stray temporary file
            pathlib.Path(tmp).unlink(missing_ok=True)


def compile_shared(sources: Mapping[str, str], name: str, *, cc: str | None = None,
                   flags: Sequence[str] = ("-std=c99", "-O2"), cache_dir: pathlib.Path | None = None
                   ) -> pathlib.Path:
    """Compile C ``sources`` (file name → text; ``.h`` files are only written) into a shared library.

    ``cc`` defaults to ``$CC`` or ``gcc``; the command is ``cc <flags> -fPIC -shared *.c -o lib -lm``.
    The result is cached under ``$MRM_CODEGEN_CACHE`` (default ``~/.cache/mrm-codegen``) by a hash of
    the compiler, flags, names and contents, and written atomically (safe for concurrent callers).
    Returns the path of the ``.so`` (load it with ``ctypes.CDLL``). Raises ``RuntimeError`` with the
    compiler output on failure.
    """
    if not name.replace("_", "").replace("-", "").isalnum():
        raise ValueError(f"bad library name {name!r}")
    compiler = cc or os.environ.get("CC") or "gcc"
    exe = shutil.which(compiler)
    if exe is None:
        raise RuntimeError(f"C compiler {compiler!r} not found")
    h = hashlib.sha256()
    for part in (compiler, "\0".join(flags)):
        h.update(part.encode() + b"\1")
    for fname in sorted(sources):
        h.update(fname.encode() + b"\0" + sources[fname].encode() + b"\1")
    out_dir = cache_dir or cache_root()
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name}-{h.hexdigest()[:20]}.so"
    if target.exists():
        return target
    with entry_lock(out_dir, target.name):
        if not target.exists():  # another process may have built it while this one waited
            _compile(exe, flags, sources, out_dir, target)
    return target


def _compile(exe: str, flags: Sequence[str], sources: Mapping[str, str], out_dir: pathlib.Path,
             target: pathlib.Path) -> None:
    with tempfile.TemporaryDirectory(prefix="mrm-cc-") as tmp:
        tdir = pathlib.Path(tmp)
        c_files = []
        for fname in sorted(sources):
            p = tdir / fname
            p.write_text(sources[fname])
            if fname.endswith(".c"):
                c_files.append(str(p))
        # per process and thread: concurrent callers (xdist workers, a sweep's threads) each write their own file
        tmp_lib = out_dir / f".{target.name}.{os.getpid()}.{threading.get_ident()}.tmp"
        cmd = [exe, *flags, "-fPIC", "-shared", f"-I{tdir}", *c_files, "-o", str(tmp_lib), "-lm"]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                raise RuntimeError(f"compilation failed: {' '.join(cmd)}\n{res.stdout}{res.stderr}")
            os.replace(tmp_lib, target)
        finally:  # also on Ctrl-C: no half-written library is left in the cache
            tmp_lib.unlink(missing_ok=True)


class GeneratedC:
    def __init__(self, path: pathlib.Path | str, functions: Sequence[Function],
                 precision: Precision | str = Precision.DOUBLE,
                 prefix: str = "mrm_", suffix: str = "_eval") -> None:
        self.lib = ctypes.CDLL(str(path))
        double = Precision.parse(precision, "precision") is Precision.DOUBLE
        self.dtype = np.float64 if double else np.float32
        ctype = ctypes.c_double if double else ctypes.c_float
        self._ptr = ctypes.POINTER(ctype)
        self.functions = {fn.name: fn for fn in functions}
        self._symbols = {}
        for fn in functions:
            f = getattr(self.lib, prefix + fn.name + suffix)
            f.argtypes = [self._ptr] * (len(fn.inputs) + len(fn.outputs))
            f.restype = None
            self._symbols[fn.name] = f

    def __call__(self, name: str, *inputs: np.ndarray) -> list[np.ndarray]:
        """Outputs of function ``name``; inputs (size,) or (batch, size), converted to the library's type."""
        fn = self.functions[name]
        arrs = [np.asarray(a, dtype=self.dtype) for a in inputs]
        single = arrs[0].ndim == 1
        arrs = [np.atleast_2d(a) for a in arrs]
        batch = max(a.shape[0] for a in arrs)
        arrs = [np.ascontiguousarray(np.broadcast_to(a, (batch, p.size))) for a, p in
                zip(arrs, fn.inputs, strict=True)]
        outs = [np.zeros((batch, p.size), dtype=self.dtype) for p in fn.outputs]
        f = self._symbols[name]
        for b in range(batch):
            f(*[a[b].ctypes.data_as(self._ptr) for a in arrs], *[o[b].ctypes.data_as(self._ptr) for o in outs])
        return [o[0] for o in outs] if single else outs
