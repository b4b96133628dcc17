"""``python -m cosim.describe``: the command of :mod:`cosim.studies.paper.docs_tables`, where it is documented.

Print the model parameters and the FTMPC tube of each case as Markdown: ``python -m cosim.describe``.
"""
import sys

from cosim.studies.paper.docs_tables import main

if __name__ == "__main__":
    sys.exit(main())
