"""Every command's ``--help`` (issue 22): an example, and the exit-status line the README promises."""

import re

import pytest
from click.testing import CliRunner

from fourtex.cli.main import COMMANDS, main


def help_text(command: str) -> str:
    r = CliRunner().invoke(main, [command, "--help"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return r.output


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_has_an_example_and_every_exit_status(command):
    text = help_text(command)
    example = re.search(r"Examples?:\s+(fourtex \S+)", text)
    assert example and example.group(1) == f"fourtex {command}", f"{command} --help has no example of itself"
    m = re.search(r"Exit\s+status:(.*?)(?:\n\s*\n|\Z)", text, re.S)
    assert m, f"{command} --help has no 'Exit status:' paragraph"
    sentence = " ".join(m.group(1).split())
    for status in ("0", "1", "2", "130"):
        assert re.search(rf"(?<![\d.]){status}(?![\d.]) ", sentence), (command, status, sentence)
