"""The run stage: a scenario run (solver choice, `--set` settings, steady-state method) and
writing it (summary.json, timeseries.csv, figures)."""
