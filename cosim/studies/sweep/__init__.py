"""Fault-tolerance envelope sweeps on Dask (``python -m cosim.sweep``, docs/sweeps.md).

``plan`` expands a spec (:mod:`cosim.config.sweep_spec`) into runs, ``point`` runs one, ``cluster``
ships the FMUs and the runs to Dask workers, ``runner`` drives a sweep, ``store`` keeps its records
and table, ``analysis`` and ``plots`` say what it found; the command line is :mod:`cosim.cli.sweep_command`.
"""
