"""``mrm-codegen verify``: the paper's gain and stability conditions, checked on the symbolic model the code
is generated from (issue 5).

    run_verify(spec_path, out_dir) -> 0 (every required condition PROVED) | 1 (some not) | 2 (bad input)

Modules: :mod:`.verdict` (verdicts, decision rules), :mod:`.ball` (ball arithmetic on SymPy expressions and
CasADi tapes), :mod:`.theorem1` (certified m_iv5, m_iv6), :mod:`.constants` (exact conditions),
:mod:`.sampled_loop` (spectral radius of the linearised loop < 1: the condition), :mod:`.linearisation`
(the loop and its Jacobian), :mod:`.spectral` (certified bounds on a spectral radius), :mod:`.trajectory`
(sampled conditions on a simulated run), :mod:`.report` (outputs).
"""

from __future__ import annotations

from mrm_codegen.verify.runner import VerifyResult, run_verify, verify_spec

__all__ = ["VerifyResult", "run_verify", "verify_spec"]
