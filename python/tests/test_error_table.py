"""The Python table of docs/errors.md as it stands: every call raises the documented
exception type with the documented first line of its message (`{data}` is
`millsim.DATA_DIR`)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import millsim
from millsim import MillsimError  # noqa: F401  (the calls' namespace)

DOC = Path(__file__).resolve().parents[2] / "docs" / "errors.md"


def rows() -> list[tuple[str, str, str]]:
    section = DOC.read_text().split("\n## Python")[1]
    table = []
    for line in section.splitlines():
        if not line.startswith("| ") or line.startswith("| what you did"):
            continue
        cells = [c.strip().strip("`").strip() for c in line.strip("|").split(" | ")]
        assert len(cells) == 3, line
        kind, message = re.match(r"(\w+): (.*)", cells[2]).groups()
        table.append((cells[1], kind, message))
    return table


def test_the_table_has_the_cases():
    assert len(rows()) >= 6


@pytest.mark.parametrize("call,kind,message", rows())
def test_a_documented_refusal_is_what_python_raises(call, kind, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(Exception) as raised:
        eval(call, {"millsim": millsim})  # the documented call, as a user types it
    assert type(raised.value).__name__ == kind, repr(raised.value)
    first = str(raised.value).splitlines()[0]
    assert first == message.replace("{data}", millsim.DATA_DIR)
