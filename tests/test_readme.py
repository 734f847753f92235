"""The README is short, its quickstart is two commands, and every link it has,
and every link of the user guide (``docs/api/guide/*.md``), leads somewhere.

A relative link must name a file of the repository (not a folder), and a
``#anchor`` into a Markdown file one of its headings (GitHub's anchor of it,
which MyST uses too).  The docs build (``python -m sphinx -W ...``) resolves
the same links through MyST and fails on a broken one; this test checks them
without Sphinx.
"""

import re
import sys
import tempfile
import unittest
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs" / "api"
GUIDE = DOCS / "guide"
MAX_LINES = 300

#: A Markdown link or image: ``[text](target)`` / ``![alt](target "title")``.
LINK = re.compile(r"\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^\s*```")


def _docs_extension():
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        import cmd_drake_docs
    finally:
        sys.path.pop(0)
    return cmd_drake_docs


def prose_lines(text: str, code_spans: bool = False):
    """The lines of a Markdown text with fenced blocks blanked and (unless
    ``code_spans``) code spans removed, neither holding links; numbered from 1."""
    out, fenced = [], False
    for n, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            line = ""
        out.append((n, "" if fenced else line if code_spans else re.sub(r"`[^`]*`", "", line)))
    return out


def slug(heading: str) -> str:
    """GitHub's anchor of a heading (MyST's ``myst_heading_anchors`` too)."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(path: Path) -> set:
    """The anchors of a Markdown file's headings."""
    text = path.read_text(encoding="utf-8")
    return {slug(m.group(1)) for _, line in prose_lines(text, code_spans=True)
            if (m := re.match(r"^#{1,6}\s+(.*)$", line))}


def broken_links(path: Path, root: Path = ROOT, generated=()) -> list:
    """``"file:line: target: reason"`` for every relative link of a Markdown file
    that does not lead to a file of ``root`` (or to a heading of it).  A link
    into ``docs/api/_generated/`` names a page the docs build writes: it must be
    one of ``generated``."""
    out = []
    where = path.relative_to(root).as_posix()
    for n, line in prose_lines(path.read_text(encoding="utf-8")):
        for target in LINK.findall(line):
            if re.match(r"^[a-zA-Z][\w+.-]*:", target):       # a URL, mailto:
                continue
            file, _, anchor = target.partition("#")
            dest = (path.parent / file).resolve() if file else path
            generated_dir = (root / "docs" / "api" / "_generated").resolve()
            if dest.parent == generated_dir:
                reason = None if dest.name in generated else "not a generated page"
            elif root.resolve() not in dest.parents:
                reason = "outside the repository"
            elif not dest.is_file():
                reason = "no such file" if not dest.exists() else "not a file"
            elif anchor and (dest.suffix != ".md" or anchor not in anchors(dest)):
                reason = "no such heading"
            else:
                reason = None
            if reason:
                out.append(f"{where}:{n}: {target}: {reason}")
    return out


class ReadmeTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.docs = _docs_extension()
        cls.text = README.read_text(encoding="utf-8")

    def test_short(self):
        n = len(self.text.splitlines())
        self.assertLessEqual(n, MAX_LINES, f"README.md has {n} lines: move some into "
                                           f"docs/api/guide/ and link the page")

    def test_every_link_leads_somewhere(self):
        broken = []
        for path in [README] + sorted(GUIDE.glob("*.md")):
            broken += broken_links(path, generated=self.docs.generated_pages())
        self.assertEqual(broken, [])

    def test_the_link_check_finds_what_it_should(self):
        with tempfile.TemporaryDirectory() as d:
            root = Path(d)
            (root / "docs" / "api" / "guide").mkdir(parents=True)
            (root / "LICENSE").write_text("")
            (root / "docs" / "api" / "guide" / "a.md").write_text(
                "# Page A\n\n## The `x` section: one\n\n"
                "[in page](#page-a) [other](../../../README.md)\n")
            page = root / "README.md"
            page.write_text(
                "# Title\n\n[ok](docs/api/guide/a.md#the-x-section-one) [lic](LICENSE)\n"
                "[url](https://example.com) `[code](nope.md)`\n\n```sh\n[fenced](nope.md)\n```\n"
                "[gone](docs/api/guide/b.md) [anchor](docs/api/guide/a.md#nope)\n"
                "[folder](docs/api) [up](../x.md) [here](#title) [there](#nope)\n"
                "![img](docs/pic.png) [gen](docs/api/_generated/ref.rst) "
                "[gen2](docs/api/_generated/zz.rst)\n")
            got = broken_links(page, root, generated=["ref.rst"])
            self.assertEqual(got, [
                "README.md:9: docs/api/guide/b.md: no such file",
                "README.md:9: docs/api/guide/a.md#nope: no such heading",
                "README.md:10: docs/api: not a file",
                "README.md:10: ../x.md: outside the repository",
                "README.md:10: #nope: no such heading",
                "README.md:11: docs/pic.png: no such file",
                "README.md:11: docs/api/_generated/zz.rst: not a generated page"])
            self.assertEqual(broken_links(root / "docs" / "api" / "guide" / "a.md", root), [])

    def test_every_guide_page_is_linked_and_built(self):
        pages = sorted(p.stem for p in GUIDE.glob("*.md"))
        self.assertTrue(pages)
        linked = sorted(set(re.findall(r"\]\(docs/api/guide/(\w+)\.md[#)]", self.text)))
        self.assertEqual(linked, pages, "the README links every page of the user guide")
        index = (DOCS / "index.rst").read_text(encoding="utf-8")
        toctree = re.findall(r"^   (\S+)$", index, re.M)
        for page in pages:
            self.assertIn(f"guide/{page}", toctree, "a guide page in docs/api/index.rst")
        self.assertIn("_generated/readme", toctree)

    def test_quickstart_is_two_commands_after_the_system_packages(self):
        start = self.text.index("\n## Quickstart\n")
        section = self.text[start:self.text.index("\n## ", start + 1)]
        blocks = re.findall(r"^```sh\n(.*?)^```$", section, re.S | re.M)
        self.assertEqual(len(blocks), 2, "the quickstart: the main job, then the tests")
        main, tests = (b.strip() for b in blocks)
        self.assertEqual(len(main.splitlines()), 1)
        self.assertEqual(len(tests.splitlines()), 1)
        self.assertIn("cmd-drake run diagrams/gap_navigation.yaml", main)
        self.assertIn('".[test]"', tests)
        packages = section.index("apt-get install -y chromium graphviz")
        self.assertLess(packages, section.index(tests), "system packages before the tests")
        self.assertNotIn("sudo apt-get", self.text, "the install works as root: no bare sudo")

    def test_the_docs_page_of_the_readme_resolves_its_links(self):
        """The docs build reads the README from docs/api/_generated/ with every
        relative target moved there; each leads to the same file as from the root."""
        out = DOCS / "_generated"
        moved = self.docs.markdown_links(self.docs.readme_md(out))
        original = self.docs.markdown_links(self.text)
        self.assertEqual(len(moved), len(original))
        self.assertTrue(original)
        for a, b in zip(original, moved):
            self.assertEqual((ROOT / a).resolve(), (out / b).resolve(), (a, b))


if __name__ == "__main__":
    unittest.main()
