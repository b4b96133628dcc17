"""``python -m cosim.bench``: the command of :mod:`cosim.studies.speed.breakdown`, where it is documented.

Controller timing benchmark: ``python -m cosim.bench [--horizons 10,20,30] [--stop 5]``.
"""
import sys

from cosim.studies.speed.breakdown import main

if __name__ == "__main__":
    sys.exit(main())
