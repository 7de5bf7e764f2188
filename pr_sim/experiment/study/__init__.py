"""Studies: many runs of one scenario over grids and random samples, on a local pool or a Dask cluster.

- :mod:`.samplers`: ``uniform(a, b)``, ``normal(mu, sigma)``, ``choice([...])``, ``loguniform(a, b)``,
  ``randint(a, b)``, each drawn from the study seed.
- :mod:`.spec`: the study file (TOML) and the command line's ``--set`` / ``--vary`` as one :class:`Study`.
- :mod:`.plan`: the runs (their overrides, folder names), validated fast, and the study's fingerprint.
- :mod:`.worker`: one run, in whichever process runs it; returns metrics and trace bytes.
- :mod:`.engines`: the local process pool and Dask, one result.
- :mod:`.store`: the study folder (resumable), each run's files, ``summary.parquet`` / ``summary.csv``.
- :mod:`.report`: ``report.md`` and its figures.
- :mod:`.progress`: progress lines on stderr.
- :mod:`.execute`: all of the above with clean SIGINT / SIGTERM handling (:func:`run_study`).
"""
