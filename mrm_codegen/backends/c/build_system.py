"""The build files of a ``generate`` output: ``c/Makefile``, ``c/CMakeLists.txt`` and, with a target, its
Makefile rules and CMake toolchain file (:mod:`.targets`).

Every library name in them follows from the first precision generated (``lib<basename>.a``, the CMake
package ``<basename>``): ``mrm_aci`` when the double library is there, ``mrm_aci_f32`` for a single-only
output. docs/embedded.md's table of names is checked against these files (tests/generate/test_library_names.py).
"""

from __future__ import annotations

from collections.abc import Sequence

from mrm_codegen.backends.c import targets
from mrm_codegen.backends.c.build import emit_cmake, emit_makefile
from mrm_codegen.backends.c.library import LIBRARY_NAMES
from mrm_codegen.options import Precision


def build_system_files(precs: Sequence[Precision], tgt: targets.Target | None) -> dict[str, str]:
    """Relative path → text of the build files for the generated precisions (in generate's order) and
    target (None: host only)."""
    bases = [LIBRARY_NAMES[p][0] for p in precs]
    single = LIBRARY_NAMES[Precision.SINGLE][0] if Precision.SINGLE in precs else None
    files = {"c/Makefile": emit_makefile(bases, single), "c/CMakeLists.txt": emit_cmake(bases, single)}
    if tgt is not None:
        libraries = [(p, LIBRARY_NAMES[p][0]) for p in precs]
        files.update({f"c/{name}": text for name, text in targets.target_files(tgt, libraries).items()})
    return files
