"""``python -m cosim.studies.c_host_speed``: the documented command, kept; the module is
:mod:`cosim.studies.speed.c_host_speed`, where it is documented."""
import sys

from cosim.studies.speed.c_host_speed import main

if __name__ == "__main__":
    sys.exit(main())
