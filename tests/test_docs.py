"""The project stands on its own: what its code, tests and scenes cite is in docs/.

- every ``docs/NAME.md`` named anywhere in the sources exists;
- every section cited as ``docs/NAME.md, "Section"`` (or ``docs/NAME.md "Section"``) is a
  heading of that document;
- no source names a path outside the repository (the seed folder one level up) or a
  machine's absolute path, this file included.
"""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [p for pattern in ("*.py", "*.toml", "*.md", "*.cpp", "*.h", "CMakeLists.txt", "gears")
           for p in ROOT.rglob(pattern)
           if not {".venv", "build", ".git"} & set(p.relative_to(ROOT).parts)
           and ".egg-info" not in str(p)]
CITATION = re.compile(r"docs/([a-z_]+)\.md(?:,?\s+\"([^\"]+)\")?")
# The markers of a path outside the repository, spelt in pieces so that this file, which
# names them, passes its own check: the seed folder one level up, and machines' folders.
_UP, _SEED = "..", "shared"
_MACHINE = ("work", "home", "root", "Users")
OUTSIDE = re.compile("|".join([re.escape(f"{_UP}/{_SEED}")]
                              + [re.escape(f"/{d}/") for d in _MACHINE]))


def cited(text: str) -> list[tuple[str, str]]:
    return [(m.group(1), " ".join((m.group(2) or "").split())) for m in CITATION.finditer(text)]


def headings(doc: Path) -> set[str]:
    return {line.lstrip("#").strip() for line in doc.read_text().splitlines()
            if line.startswith("#")}


def test_every_cited_document_and_section_is_in_docs():
    missing = []
    for path in (p for p in SOURCES if p.name != "test_docs.py"):
        for name, section in cited(path.read_text(errors="replace")):
            doc = ROOT / "docs" / f"{name}.md"
            if not doc.is_file():
                missing.append(f"{path.relative_to(ROOT)}: docs/{name}.md")
            elif section and not any(h.startswith(section) for h in headings(doc)):
                missing.append(f"{path.relative_to(ROOT)}: docs/{name}.md \"{section}\"")
    assert missing == []
    assert len(SOURCES) > 50 and sum(len(cited(p.read_text(errors="replace")))
                                     for p in SOURCES) > 50    # the scan sees the sources


def test_no_source_names_a_path_outside_the_repository():
    bad = [f"{p.relative_to(ROOT)}:{i + 1}: {line.strip()}" for p in SOURCES
           for i, line in enumerate(p.read_text(errors="replace").splitlines())
           if OUTSIDE.search(line)]
    assert bad == []


def test_the_checks_see_a_missing_section_and_an_outside_path():
    assert cited('see docs/numerics.md, "Energy audit" and docs/x.md') == [
        ("numerics", "Energy audit"), ("x", "")]
    assert "Energy audit" in headings(ROOT / "docs" / "numerics.md")
    assert OUTSIDE.search(f"values in {_UP}/{_SEED}/reference/grinder.md")
    assert OUTSIDE.search(f"/{_MACHINE[0]}/main/tests") and not OUTSIDE.search("docs/grinder.md")
