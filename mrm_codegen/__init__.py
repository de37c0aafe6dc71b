"""mrm-codegen: the ACI controller of Dong et al. for modular robot manipulators, written once
symbolically and generated into embedded C and NumPy, verified and simulated from the same source.

Pipeline (one way): ``spec -> symbolic model -> controller -> {C, NumPy} -> tests, reports, simulation``.
"""

__version__ = "0.1.0"
