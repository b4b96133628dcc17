"""``python -m cosim COMMAND [ARGS ...]``: the one command entry (:mod:`cosim.cli.commands`)."""
import sys

from cosim.cli.commands import main

if __name__ == "__main__":
    sys.exit(main())
