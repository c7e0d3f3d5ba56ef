"""Key files: the keygen command writes one the codec loads; bad files give a readable error;
a file others may read is refused with the fix; no error shows the key."""

from __future__ import annotations

import io
import json
import os

import pytest

from firmware_protocol.keys import (
    HEADER,
    KeyFileError,
    generate_key,
    key_file_text,
    load_key,
    read_key,
    write_key,
)
from station.cli import main


def _private(path, text):
    path.write_text(text)
    path.chmod(0o600)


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
    _private(path, text)
    with pytest.raises(KeyFileError, match=expected) as caught:
        load_key(path)
    assert str(path) in str(caught.value)


def test_missing_key_file(tmp_path):
    with pytest.raises(KeyFileError, match="does not exist"):
        load_key(tmp_path / "absent.key")


def test_comments_and_whitespace_are_allowed(tmp_path):
    path = tmp_path / "k.key"
    _private(path, "# vehicle 1\n" + "0f" * 16 + "\n  " + "0F" * 16 + "  # end\n")
    assert load_key(path) == bytes([15]) * 32


def test_the_file_keygen_writes_is_the_comment_line_and_the_hex(tmp_path):
    path, key = tmp_path / "v.key", generate_key()
    write_key(path, key)
    assert path.read_text() == key_file_text(key) == f"{HEADER}\n{key.hex()}\n"
    assert HEADER.startswith("# ")


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o620, 0o660])
def test_a_key_file_others_may_read_or_write_is_refused_with_the_fix(tmp_path, mode):
    path, key = tmp_path / "open.key", generate_key()
    write_key(path, key)
    path.chmod(mode)
    with pytest.raises(KeyFileError) as caught:
        load_key(path)
    message = str(caught.value)
    assert f"chmod 600 {path}" in message and f"{mode:o}" in message, message
    assert key.hex() not in message.lower()
    path.chmod(0o600)
    assert load_key(path) == key
    path.chmod(0o400)  # read-only for its owner is private too
    assert load_key(path) == key


def test_the_station_refuses_a_key_file_open_to_others(tmp_path, capsys):
    path = tmp_path / "open.key"
    write_key(path, generate_key())
    path.chmod(0o644)
    argv = ["station", "--device", "udp://127.0.0.1:0?peer=127.0.0.1:9", "--mocap",
            "udp://127.0.0.1:0", "--key", str(path), "--no-dashboard"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--key" in err and f"`chmod 600 {path}`" in err, err


def test_keygen_force_leaves_the_replaced_file_private(tmp_path):
    path = tmp_path / "old.key"
    path.write_text("left over\n")
    path.chmod(0o644)
    assert main(["keygen", str(path), "--force"]) == 0
    assert os.stat(path).st_mode & 0o777 == 0o600


def test_a_key_on_a_stream_is_read_up_to_its_last_digit_not_to_the_end():
    key = generate_key()
    stream = io.StringIO(key_file_text(key) + "not read\n")
    assert read_key(stream) == key
    assert stream.readline() == "not read\n"
    with pytest.raises(KeyFileError, match="the key on standard input holds 16 bytes"):
        read_key(io.StringIO("# short\n" + "ab" * 16 + "\n"))


def test_no_key_error_shows_the_key(tmp_path):
    key = generate_key()
    path = tmp_path / "k.key"
    _private(path, key.hex() + "zz\n")
    with pytest.raises(KeyFileError) as caught:
        load_key(path)
    assert key.hex() not in str(caught.value)
