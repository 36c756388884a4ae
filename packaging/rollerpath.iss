; Inno Setup script for the Windows installer of RollerPath.
; Build the one-folder bundle first (make package, on Windows), then:
;   iscc /DAppVersion=0.1.0 packaging\rollerpath.iss
; Output: dist\RollerPath-<version>-setup.exe

#ifndef AppVersion
  #define AppVersion "0.1.0"
#endif

[Setup]
AppId={{6E0B1C57-3D2A-4F4B-9B8E-52C1D0A7F3A1}
AppName=RollerPath
AppVersion={#AppVersion}
AppPublisher=RollerPath
DefaultDirName={autopf}\RollerPath
DefaultGroupName=RollerPath
OutputDir=..\dist
OutputBaseFilename=RollerPath-{#AppVersion}-setup
SetupIconFile=..\resources\icons\rollerpath.ico
UninstallDisplayIcon={app}\RollerPath.exe
Compression=lzma2
SolidCompression=yes
ArchitecturesInstallIn64BitMode=x64compatible
ChangesAssociations=yes
PrivilegesRequiredOverridesAllowed=dialog

[Files]
Source: "..\dist\RollerPath\*"; DestDir: "{app}"; Flags: recursesubdirs createallsubdirs ignoreversion

[Icons]
Name: "{group}\RollerPath"; Filename: "{app}\RollerPath.exe"
; the GUI executable shows the self-test's result in a window (a console would close at once)
Name: "{group}\RollerPath self-test"; Filename: "{app}\RollerPath.exe"; Parameters: "--self-test-dialog"
Name: "{group}\Uninstall RollerPath"; Filename: "{uninstallexe}"
Name: "{autodesktop}\RollerPath"; Filename: "{app}\RollerPath.exe"; Tasks: desktopicon

[Tasks]
Name: "desktopicon"; Description: "Create a desktop icon"; Flags: unchecked

[Registry]
; Double-clicking a job archive (*.rollerpath) opens it in the archive viewer.
Root: HKA; Subkey: "Software\Classes\.rollerpath"; ValueType: string; ValueName: ""; ValueData: "RollerPath.Archive"; Flags: uninsdeletevalue
Root: HKA; Subkey: "Software\Classes\RollerPath.Archive"; ValueType: string; ValueName: ""; ValueData: "RollerPath job archive"; Flags: uninsdeletekey
Root: HKA; Subkey: "Software\Classes\RollerPath.Archive\DefaultIcon"; ValueType: string; ValueName: ""; ValueData: "{app}\RollerPath.exe,0"
Root: HKA; Subkey: "Software\Classes\RollerPath.Archive\shell\open\command"; ValueType: string; ValueName: ""; ValueData: """{app}\RollerPath.exe"" ""%1"""

[Run]
Filename: "{app}\RollerPath.exe"; Description: "Start RollerPath"; Flags: nowait postinstall skipifsilent
