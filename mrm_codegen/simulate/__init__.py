"""Closed-loop simulation of the paper's experiment (issue 4): the reference plant (docs/plant.md), ZOH loop, metrics.

``run_simulate`` is the CLI entry; ``run_closed_loop`` the Python API (see :mod:`.closed_loop`).
"""

from mrm_codegen.simulate.cli import run_simulate
from mrm_codegen.simulate.closed_loop import run_closed_loop, run_many
from mrm_codegen.simulate.log import SimulationLog

__all__ = ["SimulationLog", "run_closed_loop", "run_many", "run_simulate"]
