"""When the reader of a command's output goes away."""
from __future__ import annotations

import os
import sys


def closed_pipe() -> int:
    """The reader of our output went away (``... | head``): say nothing more, exit as a program stopped by
    SIGPIPE (141). Python's own exit would otherwise flush stdout into the closed pipe and print a traceback."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except OSError:
        pass
    return 141
