"""The desktop application: PySide6 + pyqtgraph, one module per form.

Forms call into `app.core` through `worker.GeneratorWorker` for anything that takes longer than
a frame; widgets are touched only from the GUI thread.
"""
