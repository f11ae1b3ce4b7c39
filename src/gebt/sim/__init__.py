"""The simulator: compiled trees flown by the numba kernel, and what feeds it and checks it.

`compile` (trees -> flat leaf programs), `layout` (the kernel's array rows and the task-hook contract), `kernel`
(the tick loop over lockstep groups of episodes), `drone` (the particle model's constants), `perturb` (the
reality-gap perturbations), `simulation` (the public API: `simulate`, `fly`), `distributed` (a batch over a
Dask cluster), `reference` (a pure-Python episode the tests hold the kernel to), `trace` (which nodes a tree
ticked over a recorded episode), `numba_cache` (the on-disk cache keyed on every source a kernel inlines).
Nothing here is imported by importing the package: `from gebt.sim import simulation`.
"""
