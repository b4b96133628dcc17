"""``python -m cosim.studies.compare_runs``: the documented command, kept; the module is
:mod:`cosim.studies.run.compare`, where it is documented."""
import sys

from cosim.studies.run.compare import main

if __name__ == "__main__":
    sys.exit(main())
