"""Co-simulation tooling: building the FMUs, the fmpy master, cases, reports and benchmarks."""
