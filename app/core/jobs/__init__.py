"""One tracking job, from its inputs to its outputs.

This package owns the job set-up (`setup`: a `JobPlan` and `open_job`, which find the
calibration, ground plane and roller figures, build the pass-map and tracker configurations,
check the image sizes and open the recorders), the running session that feeds frames through
the tracker into the pass map and the recorder (`session.JobRun`), the live state a viewer
shows (`live.LiveRun`) and the files a job leaves (`output`: trajectory CSV, job folder, the
output folder written as one set). The CLI, the GUI and the self-test all start a job through
it, so a job is set up the same way everywhere.
"""
