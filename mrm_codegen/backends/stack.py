"""Worst-case stack of a program on a Cortex-M target: the call graph read from its disassembly (bl and
tail-call b targets; indirect calls flagged), each function's frame from gcc's ``-fstack-usage`` or, for
code compiled elsewhere (newlib), bounded from its pushes and sp adjustments, and the deepest path
(recursion, a cycle of the graph, is refused)."""

from __future__ import annotations

import pathlib
import re
from collections.abc import Mapping, Sequence

from mrm_codegen.backends import cross

_FUNC = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
_CALL = re.compile(r"^(bl|b|b\.w|b\.n)\s+[0-9a-f]+ <([^>+]+)>$")
_REGS = re.compile(r"\{([^}]*)\}")
_SUB_SP = re.compile(r"^sub(?:\.w|w)?\s+sp, (?:sp, )?#(\d+)$")


def operands(parts: Sequence[str]) -> str:
    """The operands of a disassembly line without objdump's comment (``@ 0x16c``, ``; <sym>``)."""
    return " ".join(p.strip() for p in parts).split("@")[0].split(";")[0].strip()


def reglist(ops: str) -> list[str]:
    m = _REGS.search(ops)
    regs: list[str] = []
    for part in (m.group(1) if m else "").split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-")
            regs += [f"{a[0]}{k}" for k in range(int(a[1:]), int(b[1:]) + 1)]
        elif part:
            regs.append(part)
    return regs


def _frame(insns: list[tuple[str, str]]) -> int:
    """An upper bound of the bytes a function (without -fstack-usage data) takes off the stack: every
    push (4 per core register), vpush (4 per s, 8 per d register) and sub sp (its immediate) in its body
    summed. A shrink-wrapped function pushes on the path that needs it, so the sum over all paths bounds
    any one; a push inside a loop would be unbounded, which the generated code and newlib's libm do not
    have (a function that moves sp by a register is refused)."""
    total = 0
    for mnemonic, ops in insns:
        if mnemonic in ("push", "push.w", "stmdb") and (mnemonic != "stmdb" or ops.startswith("sp!")):
            total += 4 * len(reglist(ops))
        elif mnemonic == "vpush":
            total += sum(8 if r.startswith("d") else 4 for r in reglist(ops))
        elif _SUB_SP.match(f"{mnemonic} {ops}"):
            total += int(_SUB_SP.match(f"{mnemonic} {ops}").group(1))
        elif mnemonic.startswith("sub") and ops.startswith("sp, ") and "#" not in ops:
            raise ValueError(f"stack: '{mnemonic} {ops}' moves sp by a register")
    return total


def call_graph(elf: pathlib.Path) -> tuple[dict[str, set[str]], dict[str, int], dict[str, bool]]:
    """From the program's disassembly: callees (bl, and b to another function's start: a tail call), the
    frame bound of :func:`_frame` in bytes, and whether the function has an indirect call (blx/bx to a register other
    than lr, whose target the graph cannot see)."""
    text = cross.disassembly(elf)
    starts: dict[str, str] = {}
    body: dict[str, list[tuple[str, str]]] = {}
    fn = None
    for raw in text.splitlines():
        line = raw.strip()
        m = _FUNC.match(line)
        if m:
            fn = m.group(2)
            starts[m.group(1).lstrip("0") or "0"] = fn
            body[fn] = []
            continue
        parts = line.split("\t")
        if fn and len(parts) >= 2 and parts[0].endswith(":"):
            body[fn].append((parts[1].strip(), operands(parts[2:])))
    calls: dict[str, set[str]] = {}
    frames: dict[str, int] = {}
    indirect: dict[str, bool] = {}
    for fn, insns in body.items():
        calls[fn] = set()
        indirect[fn] = False
        for mnemonic, ops in insns:
            m = _CALL.match(f"{mnemonic} {ops}")
            if m and m.group(2) in body and (m.group(1) == "bl" or m.group(2) != fn):
                if m.group(1) == "bl" or m.group(2) in starts.values():
                    calls[fn].add(m.group(2))
            elif mnemonic.startswith("blx") or (mnemonic.startswith("bx") and ops != "lr"):
                indirect[fn] = True
        frames[fn] = _frame(insns)
    return calls, frames, indirect


def stack_usage(su_files: Sequence[pathlib.Path]) -> dict[str, tuple[int, str]]:
    """function → (bytes, qualifier) from gcc's -fstack-usage files."""
    out = {}
    for p in su_files:
        for line in p.read_text().splitlines():
            loc, size, kind = line.rsplit("\t", 2)
            out[loc.rsplit(":", 1)[-1]] = (int(size), kind)
    return out


def worst_stack(entry: str, calls: Mapping[str, set[str]], frames: Mapping[str, int],
                su: Mapping[str, tuple[int, str]]) -> tuple[int, list[str]]:
    """The deepest stack from ``entry``: the frame of each function on the path (gcc's -fstack-usage where
    it compiled it, else the bound of :func:`_frame`) summed along the worst call chain. Raises ValueError on recursion
    (a cycle in the graph), a dynamic frame or an unseen callee."""
    memo: dict[str, tuple[int, list[str]]] = {}

    def frame(f: str) -> int:
        if f in su:
            if su[f][1] not in ("static",):
                raise ValueError(f"{f}: stack usage {su[f][1]} (-fstack-usage): not bounded at compile time")
            return su[f][0]
        return frames[f]

    def visit(f: str, path: tuple[str, ...]) -> tuple[int, list[str]]:
        if f in path:
            raise ValueError(f"recursion: {' -> '.join((*path[path.index(f):], f))}")
        if f not in calls:
            raise ValueError(f"{f}: called but not in the program")
        if f not in memo:
            best: tuple[int, list[str]] = (0, [])
            for g in sorted(calls[f]):
                d = visit(g, (*path, f))
                best = max(best, d, key=lambda x: x[0])
            memo[f] = (frame(f) + best[0], [f, *best[1]])
        return memo[f]

    return visit(entry, ())


def reachable(entries: Sequence[str], calls: Mapping[str, set[str]]) -> set[str]:
    seen: set[str] = set()
    todo = list(entries)
    while todo:
        f = todo.pop()
        if f not in seen:
            seen.add(f)
            todo += sorted(calls.get(f, ()))
    return seen
