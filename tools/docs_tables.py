"""MkDocs hook: every table sits in a ``table-scroll`` box, so a wide evidence table scrolls on its own.

Without it the widest table (the RealRTI one has fourteen columns) widens the
whole page past a 1280 px window and the navigation scrolls away with it.
"""
from __future__ import annotations

import re

_TABLE = re.compile(r"<table\b.*?</table>", re.DOTALL)


def on_page_content(html: str, **kwargs) -> str:
    return _TABLE.sub(lambda match: f'<div class="table-scroll">{match.group(0)}</div>', html)
