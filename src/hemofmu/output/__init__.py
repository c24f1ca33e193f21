"""Result -> files: summary.json, timeseries.csv, the figures, and the locked reference
summaries with the measured-figures table generated from them (docs/measured.md)."""
