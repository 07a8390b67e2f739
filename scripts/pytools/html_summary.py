#!/usr/bin/env python3
"""Summarise quadtwin's HTML flight report, parsed with Python's own HTML parser, as JSON.

  errors         end tags that close no open element, elements left open (empty when well formed)
  external_refs  src / href attributes that point off the page (the report must need no network)
  scripts        how many <script> elements
  tables         per table id, its rows (<tr>)
  deviated_rows  per table id, its rows of class "deviated"
  figures        per figure class, per data-drone, the <svg> plots inside

Usage: html_summary.py REPORT.html
"""

import json
import sys
from html.parser import HTMLParser

VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}


class Summary(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack = []
        self.errors = []
        self.external = []
        self.scripts = 0
        self.tables = {}
        self.deviated = {}
        self.figures = {}
        self.table = None
        self.figure = None

    def handle_starttag(self, tag, attrs):
        self.open(tag, dict(attrs), closes=tag not in VOID)

    def handle_startendtag(self, tag, attrs):
        self.open(tag, dict(attrs), closes=False)

    def open(self, tag, attrs, closes):
        for key in ("src", "href", "xlink:href"):
            value = attrs.get(key) or ""
            if value and not value.startswith("#"):
                self.external.append(value)
        if tag == "script":
            self.scripts += 1
        if tag == "table":
            self.table = attrs.get("id", "?")
            self.tables.setdefault(self.table, 0)
            self.deviated.setdefault(self.table, 0)
        if tag == "tr" and self.table is not None:
            self.tables[self.table] += 1
            if "deviated" in (attrs.get("class") or "").split():
                self.deviated[self.table] += 1
        if tag == "figure":
            self.figure = (attrs.get("class", "?"), attrs.get("data-drone", "?"))
            self.figures.setdefault(self.figure[0], {}).setdefault(self.figure[1], 0)
        if tag == "svg" and self.figure is not None:
            self.figures[self.figure[0]][self.figure[1]] += 1
        if closes:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1] if self.stack else 'nothing'}")
            if tag in self.stack:
                while self.stack.pop() != tag:
                    pass
            return
        self.stack.pop()
        if tag == "table":
            self.table = None
        if tag == "figure":
            self.figure = None


def main():
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    parser = Summary()
    with open(sys.argv[1], encoding="utf-8") as f:
        parser.feed(f.read())
    parser.close()
    errors = parser.errors + [f"<{tag}> left open" for tag in parser.stack]
    json.dump(
        {
            "errors": errors,
            "external_refs": parser.external,
            "scripts": parser.scripts,
            "tables": parser.tables,
            "deviated_rows": parser.deviated,
            "figures": parser.figures,
        },
        sys.stdout,
    )
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
