"""``python -m cosim.studies.detector_roc``: the documented command, kept; the module is
:mod:`cosim.studies.paper.detector_roc`, where it is documented."""
import sys

from cosim.studies.paper.detector_roc import main

if __name__ == "__main__":
    sys.exit(main())
