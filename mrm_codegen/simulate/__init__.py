"""Closed-loop simulation of the paper's experiment (issue 4): plant of notes §3, ZOH loop, metrics."""

from mrm_codegen.simulate.log import SimulationLog

__all__ = ["SimulationLog"]
