"""Simulation: the lockstep runner, its vision worker, realism presets, the navigator variants, experiments."""
