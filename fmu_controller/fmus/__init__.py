"""The controller FMU classes: the port contract every heading controller shares (``controller``), FTMPC.fmu
(``ftmpc``), BFTC.fmu (``bftc``) and Guidance.fmu (``guidance``)."""
