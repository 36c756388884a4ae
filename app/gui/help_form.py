"""The Help form: the user guide from resources/help/, with a table of contents."""

from __future__ import annotations

from PySide6.QtCore import QUrl
from PySide6.QtWidgets import QHBoxLayout, QListWidget, QTextBrowser, QWidget

from app.core.paths import resources_dir
from app.gui.context import AppContext

TOPICS = (
    ("index.md", "Overview"),
    ("calibrate.md", "1. Calibrate the camera"),
    ("ground-plane.md", "2. Set up the ground plane"),
    ("tracking.md", "3. Track a job"),
    ("archive.md", "4. Review and export"),
    ("inspector.md", "5. QC records for the inspector"),
    ("thermal.md", "6. Mat temperature at every pass"),
    ("site.md", "7. Several rollers, one site map"),
    ("working-day.md", "Keys, night mode, opening files"),
    ("troubleshooting.md", "Troubleshooting"),
)


class HelpForm(QWidget):
    def __init__(self, ctx: AppContext) -> None:
        super().__init__()
        self.setWindowTitle("RollerPath Help")
        layout = QHBoxLayout(self)
        self.topics = QListWidget()
        self.topics.setMaximumWidth(220)
        self.browser = QTextBrowser()
        self.browser.setOpenExternalLinks(False)
        self.browser.anchorClicked.connect(self._follow)
        self.folder = resources_dir() / "help"
        self.files = [f for f, _ in TOPICS if (self.folder / f).exists()]
        for f, title in TOPICS:
            if (self.folder / f).exists():
                self.topics.addItem(title)
        self.topics.currentRowChanged.connect(self.show_topic)
        layout.addWidget(self.topics)
        layout.addWidget(self.browser, 1)
        self.resize(900, 620)
        if self.files:
            self.topics.setCurrentRow(0)
        else:
            self.browser.setPlainText(f"The help files are missing from {self.folder}.")

    def show_topic(self, row: int) -> None:
        if 0 <= row < len(self.files):
            path = self.folder / self.files[row]
            self.browser.setMarkdown(path.read_text(encoding="utf-8"))
            self.browser.document().setBaseUrl(QUrl.fromLocalFile(str(path)))

    def _follow(self, url: QUrl) -> None:
        name = url.fileName()
        if name in self.files:
            self.topics.setCurrentRow(self.files.index(name))


def create(ctx: AppContext) -> HelpForm:
    return HelpForm(ctx)
