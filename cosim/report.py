"""``python -m cosim.report``: the command of :mod:`cosim.studies.paper.reproduction`, where it is documented.

Paper vs ours: ``python -m cosim.report`` runs the three cases and writes docs/reproduction.md.
"""
import sys

from cosim.studies.paper.reproduction import main

if __name__ == "__main__":
    sys.exit(main())
