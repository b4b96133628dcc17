"""``python -m cosim.studies.sea_acceptance``: the documented command, kept; the module is
:mod:`cosim.studies.paper.sea_acceptance`, where it is documented."""
import sys

from cosim.studies.paper.sea_acceptance import main

if __name__ == "__main__":
    sys.exit(main())
