"""``python -m cosim.bench``: the command of :mod:`cosim.studies.speed.bench`, where it is documented.

Controller timing benchmark: ``python -m cosim.bench [--horizons 10,20,30] [--stop 5]``.
"""
import sys

from cosim.studies.speed.bench import main

if __name__ == "__main__":
    sys.exit(main())
