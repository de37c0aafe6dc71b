"""``mrm-codegen sweep`` and ``mrm-codegen tune`` (issue 13): Monte Carlo robustness of one spec and the search
for certified gains, both as tasks on Dask distributed.

``space.py`` the gain space (``[tune]``) and the plant draws; ``task.py`` the one evaluation a worker runs;
``engine.py`` the Dask client; ``sweep.py`` and ``search.py`` the two commands; ``report.py`` their outputs.
"""
