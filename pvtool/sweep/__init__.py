"""Monte Carlo and sensitivity sweeps (``pvtool sweep``; docs/sweeps.md).

:mod:`~pvtool.sweep.spec` reads the sweep TOML, :mod:`~pvtool.sweep.plant` applies a
sample's parameters to the simulated rig (the controller keeps the model),
:mod:`~pvtool.sweep.design` draws the samples (``random``, ``lhs``, ``sobol`` with
:mod:`scipy.stats.qmc`; ``corners``, an orthogonal array of the ranges' ends),
:mod:`~pvtool.sweep.run` runs them in chunks on local worker
processes or a Dask cluster, :mod:`~pvtool.sweep.results` writes the rows and
``sweep.json`` and :mod:`~pvtool.sweep.sensitivity` the Sobol indices.
"""
