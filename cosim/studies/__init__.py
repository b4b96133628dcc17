"""One-off measurements (studies) of the FMUs, run by hand: ``python -m cosim.studies.<name>``."""
