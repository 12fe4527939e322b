"""The user documentation stays in step with the code (the site itself is checked by
``mkdocs build --strict`` in ./run test: nav, links and anchors inside docs/)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_cli_reference_lists_every_command():
    from solver_service.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    commands = set(sub.choices)
    page = (ROOT / "docs/reference/cli.md").read_text()
    listed = set(re.findall(r"^\| `([a-z-]+)` \|", page, flags=re.M))
    assert commands, "no subcommands discovered"
    assert listed == commands, f"missing: {sorted(commands - listed)}; stale: {sorted(listed - commands)}"


def test_the_readme_is_short_and_its_links_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    local = [t for t in targets if not re.match(r"[a-z]+://", t)]
    assert len(local) > 10  # the tour's pictures and the documentation table
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, f"README links to missing files: {missing}"
