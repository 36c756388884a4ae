"""One tracking job, from its inputs to its outputs.

This package owns the job set-up (calibration + ground plane + source + pass-map and tracker
configuration), the running session that feeds frames through the tracker into the pass map
and the recorder (`JobRun`), and the files a job leaves in its output folder. The CLI, the GUI
and the self-test all start a job through it, so a job is set up the same way everywhere.
"""
