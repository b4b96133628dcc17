"""What is learnt from runs, one sub-package per job::

    run/        the Python API of a run (run_case), its files, the in-process closed loop
    analysis/   metrics, false alarms, the verdict
    figures/    the paper's figures, their styles, any signals of a results folder
    sweep/      fault-tolerance envelope sweeps on Dask
    paper/      the paper report, golden tables, generated docs tables, the campaigns at sea, ROC curves
    speed/      benchmarks

The modules flat here are the documented commands of their old paths (``python -m
cosim.studies.<name>``), kept so those commands work: each forwards to its module in a sub-package.
"""
