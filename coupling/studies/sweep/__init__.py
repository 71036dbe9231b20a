"""Design studies on Dask (`gears sweep`): the design (``design.py``: --vary, grid, Latin
hypercube, Sobol), its execution (``runner.py``: dask.distributed, results.csv, resume,
progress) and its analysis (``analysis.py``: distributions, Spearman, Sobol indices,
plots, report.md)."""
