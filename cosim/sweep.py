"""``python -m cosim.sweep SPEC [options]``: fault-tolerance envelope sweeps on Dask (docs/sweeps.md).

The command lives in :mod:`cosim.cli.sweep_command`.
"""
import sys

from cosim.cli.sweep_command import main

if __name__ == "__main__":
    sys.exit(main())
