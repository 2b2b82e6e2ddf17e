"""The README's two set-up commands are the ones CI runs and the CLI knows."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Set-up on a fresh machine", 1)[1].split("\n## ", 1)[0]
    return [line.strip() for line in section.splitlines() if line.startswith("    ") and line.strip()]


def test_readme_has_exactly_two_setup_commands():
    cmds = _commands()
    assert len(cmds) == 2, cmds
    assert all(c.startswith("python3 -m venv .venv && . .venv/bin/activate && pip install ") for c in cmds)


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    test_cmd = _commands()[1]
    assert test_cmd.endswith("&& pytest")
    assert test_cmd in ci


def test_main_command_is_a_known_cli_command():
    from studies.cli import build_parser

    main_cmd = _commands()[0].split("&& ")[-1]
    argv = main_cmd.split()[1:]
    assert main_cmd.split()[0] == "drumopt"
    args = build_parser().parse_args(argv)
    assert callable(args.func)


def test_every_file_the_readme_names_is_in_the_repository():
    text = (ROOT / "README.md").read_text()
    named = set(re.findall(r"(?<![\w/.])((?:docs|studies|benchmarks|examples)/[\w./-]+\.(?:md|png|toml|py|ipynb))", text))
    named |= set(re.findall(r"\]\(([\w./-]+)\)", text))
    assert "docs/validation.md" in named and "docs/quickstart_slice.png" in named
    missing = sorted(n for n in named if not (ROOT / n).exists())
    assert not missing, missing
