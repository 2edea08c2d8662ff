"""The commands people run: the CLI, demo, launcher, scenarios and report, benchmarks."""
