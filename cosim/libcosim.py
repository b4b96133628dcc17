"""``python -m cosim.libcosim``: the command of :mod:`cosim.interop.libcosim_runner`, where it is documented.

Run a case with OSP libcosim instead of our master: ``python -m cosim.libcosim case1|case2|case3|case2_los|case1_sea|case.toml``.
"""
import sys

from cosim.interop.libcosim_runner import main

if __name__ == "__main__":
    sys.exit(main())
