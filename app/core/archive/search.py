"""The archive's job search: one meaning for `archive list --search` and the archive form.

Plain words are a substring (case-insensitive) of the name, site, project, lot, lane, mix,
roller, operator, source, status or notes; `field:value` narrows to one field
(`lot:12 project:"I-90 east" lift:2 recorded:2026-06`).
"""

from __future__ import annotations

import re

# columns a plain search word is looked for in; `field:value` searches one of SEARCH_FIELDS
SEARCH_COLUMNS = (
    "name",
    "site",
    "project",
    "lot",
    "lane",
    "mix",
    "roller",
    "operator",
    "source",
    "status",
    "notes",
)
SEARCH_FIELDS = (*SEARCH_COLUMNS, "lift", "recorded")
_FIELD_TOKEN = re.compile(r"(?i)\b(" + "|".join(SEARCH_FIELDS) + r')\s*[:=]\s*("[^"]*"|\S+)')


def _like(text: str) -> str:
    return "%" + text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_") + "%"


def search_condition(search: str) -> tuple[str, tuple]:
    """SQL condition and parameters of a job search.

    `lot:12 project:"I-90 east" night`: every `field:value` must match (a substring of that
    field, case-insensitive; `lift:` and `recorded:` (a UTC date prefix such as 2026-06) match
    exactly or by prefix), and the remaining text must be a substring of one of
    SEARCH_COLUMNS. An empty search matches every job.
    """
    parts, params = [], []
    for field, value in _FIELD_TOKEN.findall(search or ""):
        value = value.strip('"').strip()
        field = field.lower()
        if field == "lift":
            parts.append("CAST(lift AS TEXT) = ?")
            params.append(value)
        elif field == "recorded":
            parts.append("strftime('%Y-%m-%dT%H:%M:%S', recorded_at, 'unixepoch') LIKE ?")
            params.append(value.replace(" ", "T") + "%")
        else:
            parts.append(f"{field} LIKE ? ESCAPE '\\'")
            params.append(_like(value))
    rest = _FIELD_TOKEN.sub(" ", search or "").strip()
    if rest:
        parts.append("(" + " OR ".join(f"{c} LIKE ? ESCAPE '\\'" for c in SEARCH_COLUMNS) + ")")
        params.extend([_like(rest)] * len(SEARCH_COLUMNS))
    return (" AND ".join(parts) or "1"), tuple(params)
