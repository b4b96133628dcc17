"""``python -m cosim.studies.plant_speed``: the documented command, kept; the module is
:mod:`cosim.studies.speed.plant_speed`, where it is documented."""
import sys

from cosim.studies.speed.plant_speed import main

if __name__ == "__main__":
    sys.exit(main())
