"""The job archive: one SQLite file (`*.rollerpath`) holding every recorded job.

This package owns the archive file and everything read from it or written to it: `db` opens and
checks the file and holds the write lock, `schema` creates and migrates the tables, `records`
are the job records and their samples, `store` is the `Archive` (jobs, their details and
metadata), `recorder` streams a live run into it, `replay` rebuilds the pass map of a recorded
job at any moment, `trajectories` stores whole imported runs, and `exports` writes the QC/QA
reports (CSV, GeoJSON, PNG, PDF data) of a stored job.
"""
