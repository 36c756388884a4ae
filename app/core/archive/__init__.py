"""The job archive: one SQLite file (`*.rollerpath`) holding every recorded job.

This package owns the archive file and everything read from it or written to it: opening and
checking the database, its schema and migrations, the job records and their samples, the
recorder that streams a live run into it, the progressive replay of a recorded job, and the
QC/QA exports (CSV, GeoJSON, PNG, PDF data) made from a stored job.
"""
