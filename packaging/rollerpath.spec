# PyInstaller spec: a one-folder build of RollerPath.
#   make package            (or: pyinstaller --noconfirm packaging/rollerpath.spec)
# Produces dist/RollerPath/ with two executables sharing one set of libraries:
#   RollerPath(.exe)      the desktop application (no console window on Windows)
#   rollerpath-cli(.exe)  the command line (console), also used for --version / --self-test
# resources/ and calibration_files/ are bundled as data and found through sys._MEIPASS.
import sys
from pathlib import Path

ROOT = Path(SPECPATH).resolve().parent
sys.path.insert(0, str(ROOT))
from app import __version__  # noqa: E402

WINDOWS = sys.platform == "win32"
ICON = str(ROOT / "resources" / "icons" / ("rollerpath.ico" if WINDOWS else "rollerpath-256.png"))


def version_file():
    """Windows version resource from the package version (ignored on other systems)."""
    if not WINDOWS:
        return None
    from PyInstaller.utils.win32.versioninfo import (
        FixedFileInfo, StringFileInfo, StringStruct, StringTable, VarFileInfo, VarStruct,
        VSVersionInfo,
    )

    parts = tuple(int(p) for p in (__version__.split(".") + ["0", "0", "0"])[:4])
    return VSVersionInfo(
        ffi=FixedFileInfo(filevers=parts, prodvers=parts),
        kids=[
            StringFileInfo([StringTable("040904B0", [
                StringStruct("CompanyName", "RollerPath"),
                StringStruct("FileDescription", "RollerPath pass-count mapping"),
                StringStruct("FileVersion", __version__),
                StringStruct("ProductName", "RollerPath"),
                StringStruct("ProductVersion", __version__),
            ])]),
            VarFileInfo([VarStruct("Translation", [1033, 1200])]),
        ],
    )


datas = [
    (str(ROOT / "resources"), "resources"),
    (str(ROOT / "calibration_files"), "calibration_files"),
]
# Modules found by the CLI's command discovery (pkgutil) and by the form registry (importlib)
# are invisible to PyInstaller's static analysis: list them.
hidden = []
for folder, package in (("app/commands", "app.commands"), ("app/gui", "app.gui"), ("app/core", "app.core")):
    for path in (ROOT / folder).rglob("*.py"):
        rel = path.relative_to(ROOT / folder).with_suffix("")
        name = ".".join((package, *rel.parts)).removesuffix(".__init__")
        hidden.append(name)

# The embedded site broker (amqtt) loads its plugins by name and finds them through its package
# metadata's entry points: both are invisible to the static analysis, so bundle them.
from PyInstaller.utils.hooks import collect_submodules, copy_metadata  # noqa: E402

hidden += collect_submodules("amqtt")
datas += copy_metadata("amqtt")

a = Analysis(
    [str(ROOT / "packaging" / "launch.py")],
    pathex=[str(ROOT)],
    datas=datas,
    hiddenimports=hidden,
    excludes=["tkinter", "matplotlib", "PyQt5", "PyQt6", "PySide2", "IPython", "pytest"],
    noarchive=False,
)
pyz = PYZ(a.pure)

gui_exe = EXE(
    pyz, a.scripts, [],
    exclude_binaries=True,
    name="RollerPath",
    console=not WINDOWS,
    icon=ICON,
    version=version_file(),
)
cli_exe = EXE(
    pyz, a.scripts, [],
    exclude_binaries=True,
    name="rollerpath-cli",
    console=True,
    icon=ICON,
    version=version_file(),
)
coll = COLLECT(gui_exe, cli_exe, a.binaries, a.datas, name="RollerPath")
