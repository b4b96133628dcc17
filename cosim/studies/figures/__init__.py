"""Figures: the paper's figures of a case (``plots``), their styles and axes (``style``) and any signals of a
results folder, one panel each (``signal_panels``, the work of ``python -m cosim.plot``)."""
