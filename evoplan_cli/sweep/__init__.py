"""Sweeps: grids of runs (train + eval) on a local process pool or Ray, merged into one dataset."""
