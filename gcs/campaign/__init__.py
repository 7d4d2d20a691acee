"""``gcs campaign``: many seeded lockstep flights of the bundled vehicle on Dask (docs/campaigns.md).

:mod:`~gcs.campaign.model` reads the campaign file, :mod:`~gcs.campaign.scenarios` its scenarios,
:mod:`~gcs.campaign.matrix` makes the runs, :mod:`~gcs.campaign.runner` flies one (on a worker, on an
instance from :mod:`~gcs.campaign.instances`), :mod:`~gcs.campaign.execute` runs them as Dask futures into
a :mod:`~gcs.campaign.table`, and :mod:`~gcs.campaign.report` says what the table shows.
"""
