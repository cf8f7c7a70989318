"""MkDocs hooks: pages that are generated from the code, so the docs cannot drift from it."""

from __future__ import annotations

from typing import Any

MARKERS = {
    "<!-- scenario-reference -->": lambda: __import__("mjnav.catalog", fromlist=["markdown"]).markdown(),
}


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    for marker, make in MARKERS.items():
        if marker in markdown:
            markdown = markdown.replace(marker, make())
    return markdown
