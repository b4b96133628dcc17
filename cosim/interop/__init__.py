"""Other tools' formats and engines: SSP packages, OSP libcosim, port tables for the docs."""
