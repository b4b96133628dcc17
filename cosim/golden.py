"""``python -m cosim.golden``: the command of :mod:`cosim.studies.paper.golden_tables`, where it is documented.

Golden results: a few sampled plant states per case and controller, committed in cosim/golden/.
"""
import sys

from cosim.studies.paper.golden_tables import main

if __name__ == "__main__":
    sys.exit(main())
