"""Generated sections of Markdown reports (REPRODUCTION.md, BENCHMARKS.md), between markers."""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Sequence
from pathlib import Path


def write_section(path: str | os.PathLike, begin: str, end: str, section: str, title: str) -> Path:
    """Replace the text from ``begin`` to ``end`` in ``path`` with ``section`` (which holds both
    markers), or append it; a new file starts with ``title``. Text outside the markers stays."""
    path = Path(path)
    text = path.read_text() if path.exists() else f"{title}\n\n"
    if begin in text:
        text = re.sub(re.escape(begin) + ".*?" + re.escape(end), lambda _: section, text, flags=re.S)
    else:
        text = text.rstrip("\n") + "\n\n" + section + "\n"
    path.write_text(text)
    return path


def image_links(paths: Sequence[Path], report_dir: Path) -> list[str]:
    """Markdown image links to ``paths``, relative to the report's folder."""
    return [f"![{p.stem}]({Path(os.path.relpath(p.resolve(), report_dir)).as_posix()})" for p in paths]


def reproduction_parser(description: str) -> argparse.ArgumentParser:
    """The command line the reproduction scripts share: figures folder, report, quick, quiet."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="docs/figures", help="folder for the figures")
    parser.add_argument("--report", default="REPRODUCTION.md", help="report to write the section into")
    parser.add_argument("--quick", action="store_true", help="a short smoke run")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    return parser
