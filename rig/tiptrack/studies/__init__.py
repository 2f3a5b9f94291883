"""Monte-Carlo studies: many seeded trials, in process or on a Dask cluster (:mod:`tiptrack.studies.engine`),
and the study of the simulated trial (:mod:`tiptrack.studies.sim_trial_study`). docs/studies.md."""
