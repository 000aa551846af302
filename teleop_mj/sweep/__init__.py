"""Sweeps: many runs of one scenario over grids and random samples, into one results table.

spec (the sweep file), points (expansion, point keys, one point's run), table (results.csv,
durable and resumable), executors (a local process pool, Dask), figure (the summary figure),
command (`teleop-mj sweep`).
"""
