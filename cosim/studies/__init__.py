"""What is learnt from runs: metrics, figures, the paper report, golden tables, sweeps, benchmarks."""
