"""FMI 2.0 co-simulation texts of the controller: the C wrapper and ``modelDescription.xml``.

Both are derived from the IR ports of ``step`` (their signals carry name, unit and meaning), so the FMU's
variables are the generated library's vectors element by element, in the same order:

| value references (Real) | port | causality, variability |
|---|---|---|
| 0 … P−1 | ``params`` | parameter, fixed (start: the spec's values) |
| then | ``meas``, ``ref`` | input, continuous (sampled at each communication point) |
| then | ``u``, ``diag`` (the library's ``output`` struct) | output, discrete |

and Integer 0 ``status``, the flat API's last status code (output). The wrapper's file shape is
``templates/fmi2_cs.c.in``; the FMI headers it includes are not written here (the FMU builder takes them
from a package that ships them, :mod:`mrm_codegen.fmu`).
"""

from __future__ import annotations

import hashlib
import uuid
from collections.abc import Sequence
from xml.sax.saxutils import quoteattr

from mrm_codegen.backends.c.library import LIBRARY_NAMES, STATUS_CODES
from mrm_codegen.backends.c.printer import CPrinter
from mrm_codegen.backends.c.text import render, wrap_comment
from mrm_codegen.options import Precision
from mrm_codegen.symbolic.ir import Function

#: (port, FMI variable name prefix, causality, variability) in value-reference order
PORTS: tuple[tuple[str, str, str, str], ...] = (
    ("params", "params", "parameter", "fixed"),
    ("meas", "meas", "input", "continuous"),
    ("ref", "ref", "input", "continuous"),
    ("u", "u", "output", "discrete"),
    ("diag", "diag", "output", "discrete"),
)


def variables(step: Function) -> list[tuple[int, str, str, str, str, str]]:
    """(value reference, name, unit, description, causality, variability) of every Real variable."""
    out = []
    for port, prefix, causality, variability in PORTS:
        for s in step.port(port).signals:
            out.append((len(out), f"{prefix}.{s.name}", s.unit, s.meaning, causality, variability))
    return out


def guid(text: str) -> str:
    """A GUID that changes whenever the FMU's interface or code does: a hash of them, not a random one, so
    that the same spec and tool give the same FMU sources."""
    return "{" + str(uuid.UUID(bytes=hashlib.sha256(text.encode("utf-8")).digest()[:16], version=5)) + "}"


def emit_fmi2_wrapper(step: Function, *, precision: str, model: str, guid_text: str, period: float,
                      banner: Sequence[str] = ()) -> str:
    """``<model>_fmi2.c``: the FMI 2.0 co-simulation functions over the flat API of the library of
    ``precision`` (``LIBRARY_NAMES``)."""
    basename, prefix = LIBRARY_NAMES[precision]
    return render("fmi2_cs.c.in", {
        "MODEL": model, "BASENAME": basename, "P": prefix, "PU": prefix.upper(), "GUID": guid_text,
        "BANNER": wrap_comment(list(banner)), "PERIOD": CPrinter(Precision.DOUBLE).literal(period),
        "N_PARAMS_LAST": str(step.port("params").size - 1),
        "CT": Precision.parse(precision, "precision").c_type,
    })


def _real(v: float) -> str:
    return repr(float(v))


def model_description(step: Function, default_params: Sequence[float], *, model: str, guid_text: str,
                      period: float, description: str, tool: str, sources: Sequence[str]) -> str:
    """``modelDescription.xml`` (FMI 2.0, co-simulation) of the wrapper of :func:`emit_fmi2_wrapper`."""
    vars_ = variables(step)
    if len(default_params) != step.port("params").size:
        raise ValueError(f"{len(default_params)} default parameters for a params port of {step.port('params').size}")
    units = sorted({u for _, _, u, _, _, _ in vars_})
    status_doc = "status code of the last init/step: " + ", ".join(f"{v} {s}" for v, s, _ in STATUS_CODES)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(model)} guid={quoteattr(guid_text)}',
             f'  description={quoteattr(description)}',
             f'  generationTool={quoteattr(tool)} variableNamingConvention="structured"'
             f' numberOfEventIndicators="0">',
             f'  <CoSimulation modelIdentifier={quoteattr(model)} canHandleVariableCommunicationStepSize="true"',
             '    canInterpolateInputs="false" maxOutputDerivativeOrder="0" canGetAndSetFMUstate="false"',
             '    canSerializeFMUstate="false" providesDirectionalDerivative="false"'
             ' canBeInstantiatedOnlyOncePerProcess="false">',
             '    <SourceFiles>',
             *[f'      <File name={quoteattr(s)}/>' for s in sources],
             '    </SourceFiles>',
             '  </CoSimulation>',
             '  <UnitDefinitions>',
             *[f'    <Unit name={quoteattr(u)}/>' for u in units],
             '  </UnitDefinitions>',
             f'  <DefaultExperiment startTime="0.0" stepSize={quoteattr(_real(period))}/>',
             '  <ModelVariables>']
    index = {}  # FMI indices are 1-based over ModelVariables
    for vr, name, unit, meaning, causality, variability in vars_:
        if causality == "parameter":
            start, initial = _real(default_params[vr]), ' initial="exact"'
        elif causality == "input":
            start, initial = "0.0", ""
        else:
            start, initial = "0.0", ' initial="exact"'
        lines += [f'    <ScalarVariable name={quoteattr(name)} valueReference="{vr}" '
                  f'description={quoteattr(meaning)} causality="{causality}" variability="{variability}"'
                  f'{initial}>',
                  f'      <Real unit={quoteattr(unit)} start="{start}"/>',
                  '    </ScalarVariable>']
        index[vr] = len(index) + 1
    lines += [f'    <ScalarVariable name="status" valueReference="0" description={quoteattr(status_doc)} '
              'causality="output" variability="discrete" initial="exact">',
              '      <Integer start="0"/>',
              '    </ScalarVariable>',
              '  </ModelVariables>',
              '  <ModelStructure>',
              '    <Outputs>']
    outputs = [index[vr] for vr, _, _, _, c, _ in vars_ if c == "output"] + [len(index) + 1]
    # dependencies="": an output depends on the inputs of earlier communication points only (the wrapper)
    lines += [f'      <Unknown index="{k}" dependencies=""/>' for k in outputs]
    lines += ['    </Outputs>', '  </ModelStructure>', '</fmiModelDescription>', '']
    return "\n".join(lines)
