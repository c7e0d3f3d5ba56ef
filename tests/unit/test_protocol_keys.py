"""Key files: the keygen command writes one the codec loads; bad files give a readable error."""

from __future__ import annotations

import json
import os

import pytest

from firmware_protocol.keys import KeyFileError, load_key
from station.cli import main


def test_keygen_writes_a_private_key_that_loads(tmp_path, capsys):
    path = tmp_path / "vehicle1.key"
    assert main(["keygen", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"path": str(path), "key_bytes": 32}
    assert len(load_key(path)) == 32
    assert os.stat(path).st_mode & 0o077 == 0
    first = load_key(path)
    assert main(["keygen", str(path)]) == 2  # refuses to overwrite a key silently
    assert "already exists" in capsys.readouterr().err
    assert main(["keygen", str(path), "--force"]) == 0
    assert load_key(path) != first


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("zz" * 32, "non-hex"),
        ("ab" * 16, "holds 16 bytes"),
        ("", "holds 0 bytes"),
    ],
)
def test_bad_key_files_name_the_file_and_the_problem(tmp_path, text, expected):
    path = tmp_path / "bad.key"
    path.write_text(text)
    with pytest.raises(KeyFileError, match=expected) as caught:
        load_key(path)
    assert str(path) in str(caught.value)


def test_missing_key_file(tmp_path):
    with pytest.raises(KeyFileError, match="does not exist"):
        load_key(tmp_path / "absent.key")


def test_comments_and_whitespace_are_allowed(tmp_path):
    path = tmp_path / "k.key"
    path.write_text("# vehicle 1\n" + "0f" * 16 + "\n  " + "0f" * 16 + "  # end\n")
    assert load_key(path) == bytes([15]) * 32
