"""Several rollers, one site map: MQTT messages, the publisher with its disk spool, the combiner.

Qt-free and independent of the tracking engine, the archive and the job set-up (import-linter):
`app.core.jobs` hands the publisher its frame results, `app.commands` and `app.gui` drive it.
"""
