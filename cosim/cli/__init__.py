"""The command line: the table of ``python -m cosim COMMAND`` (``commands``), the options the case runners
share (``options``, ``set_option``: ``--set``, ``provenance``), running a case and writing its results (``results``), the
sweep's command line (``sweep_command``)."""
