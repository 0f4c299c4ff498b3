"""Campaigns over many runs: the worker pool (or a Dask cluster), the fuzzer, seed sweeps, the
Z-width trials, and the fixed-point reports (accuracy, cycles)."""
