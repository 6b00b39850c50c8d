"""Check the built documentation site: nothing fetched from the network, every notebook page shows
its figures, every public name has its API page.

    python docs/check_site.py [docs/_build/html]

Exit 0 when the site passes, 1 with one line per problem.  Run by ``.ci/run`` after
``python -m sphinx -W -n -b html docs docs/_build/html``.

- **No remote resource**: no ``src`` of ``<script>``, ``<img>``, ``<iframe>``, ``<source>``,
  ``<audio>``, ``<video>``, ``<embed>``, ``<object data>``, no ``href`` of a ``<link>`` (style sheet,
  font preload, icon, manifest) and no ``url(...)`` or ``@import`` in a style sheet or a ``style``
  attribute that starts with ``http:``, ``https:`` or ``//``.  Ordinary links (``<a href>``) are
  not fetched by the browser and may point anywhere.
- **Notebook figures**: the page of every ``notebooks/*.ipynb`` has at least one image per code
  cell that plots with ``fuzzyhinf.plotting`` (or the ensemble report), and every image it shows
  exists in the site.
- **API pages**: ``generated/fuzzyhinf.NAME.html`` for every name in ``fuzzyhinf.__all__``.
"""
from __future__ import annotations

import json
import re
import sys
from html.parser import HTMLParser
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REMOTE = re.compile(r"^\s*(https?:|//)", re.I)
CSS_URL = re.compile(r"(?:url\(\s*['\"]?|@import\s+['\"])\s*((?:https?:)?//[^'\")\s]+)", re.I)
FETCHED = {"script": "src", "img": "src", "iframe": "src", "source": "src", "audio": "src", "video": "src",
           "embed": "src", "track": "src", "object": "data", "input": "src"}


class _Resources(HTMLParser):
    """The resources an HTML page makes the browser fetch, and its images."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.fetched, self.images, self.styles = [], [], []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag in FETCHED and attrs.get(FETCHED[tag]):
            self.fetched.append((tag, attrs[FETCHED[tag]]))
        if tag == "img" and attrs.get("src"):
            self.images.append(attrs["src"])
        if tag == "link" and attrs.get("href") and not {"canonical", "next", "prev", "index", "search", "author",
                                                        "help", "license", "alternate"} & set(
                (attrs.get("rel") or "").lower().split()):
            self.fetched.append(("link", attrs["href"]))
        if attrs.get("style"):
            self.styles.append(attrs["style"])

    def handle_data(self, data):
        if self.lasttag == "style":
            self.styles.append(data)


def remote_resources(site: Path) -> list[str]:
    """Problems: resources of the site's pages and style sheets that the browser would fetch remotely."""
    problems = []
    for page in sorted(site.rglob("*.html")):
        parser = _Resources()
        parser.feed(page.read_text(encoding="utf-8", errors="replace"))
        for tag, url in parser.fetched:
            if REMOTE.match(url):
                problems.append(f"{page.relative_to(site)}: <{tag}> fetches {url}")
        for style in parser.styles:
            problems += [f"{page.relative_to(site)}: style fetches {u}" for u in CSS_URL.findall(style)]
    for sheet in sorted(site.rglob("*.css")):
        for url in CSS_URL.findall(sheet.read_text(encoding="utf-8", errors="replace")):
            problems.append(f"{sheet.relative_to(site)}: fetches {url}")
    return problems


def plotting_cells(notebook: Path) -> int:
    """Code cells of a notebook that show a fuzzyhinf figure (as ``tests/test_notebooks.py`` counts them)."""
    cells = json.loads(notebook.read_text(encoding="utf-8"))["cells"]
    sources = ["".join(c["source"]) if isinstance(c["source"], list) else c["source"]
               for c in cells if c["cell_type"] == "code"]
    return sum(("fuzzyhinf.plotting" in s or "fuzzyhinf.ensemble_report" in s) for s in sources)


def notebook_figures(site: Path) -> list[str]:
    """Problems: notebook pages without their figures, or showing images the site lacks."""
    problems = []
    for notebook in sorted((ROOT / "notebooks").glob("*.ipynb")):
        page = site / "notebooks" / f"{notebook.stem}.html"
        if not page.is_file():
            problems.append(f"no page for {notebook.relative_to(ROOT)}")
            continue
        parser = _Resources()
        parser.feed(page.read_text(encoding="utf-8"))
        shown = [src for src in parser.images if not src.startswith("data:")] + \
                [src for src in parser.images if src.startswith("data:image/")]
        wanted = plotting_cells(notebook)
        if len(shown) < wanted:
            problems.append(f"{page.relative_to(site)}: {len(shown)} images, {wanted} plotting cells")
        for src in shown:
            if not src.startswith("data:") and not (page.parent / src.split("#")[0]).resolve().is_file():
                problems.append(f"{page.relative_to(site)}: image {src} is not in the site")
    return problems


def api_pages(site: Path) -> list[str]:
    """Problems: names of ``fuzzyhinf.__all__`` without an API page."""
    import fuzzyhinf

    return [f"no API page for fuzzyhinf.{name}" for name in fuzzyhinf.__all__
            if not (site / "generated" / f"fuzzyhinf.{name}.html").is_file()]


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    site = Path(args[0]) if args else ROOT / "docs" / "_build" / "html"
    if not (site / "index.html").is_file():
        print(f"{site}: no built site (index.html missing)", file=sys.stderr)
        return 1
    problems = remote_resources(site) + notebook_figures(site) + api_pages(site)
    for problem in problems:
        print(problem, file=sys.stderr)
    pages = len(list(site.rglob("*.html")))
    print(f"{site}: {pages} pages, " + (f"{len(problems)} problem(s)" if problems else "no remote resource, "
                                         "every notebook page with its figures, every public name documented"))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
