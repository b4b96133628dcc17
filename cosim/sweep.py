"""``python -m cosim.sweep``: the command of :mod:`cosim.studies.sweep`, where it is documented.

Fault-tolerance envelope sweeps on Dask: ``python -m cosim.sweep SPEC [options]``.
"""
import sys

from cosim.studies.sweep import main

if __name__ == "__main__":
    sys.exit(main())
