"""pipetopo.text: names written into outputs as valid UTF-8."""

import os

from pipetopo.text import utf8_text

LATIN1 = os.fsdecode(b"caf\xe9")  # "café" in Latin-1: 'caf\udce9' to Python


def test_utf8_text_writes_undecodable_bytes_as_hex_and_keeps_valid_text() -> None:
    assert utf8_text(LATIN1) == "caf\\xe9"
    assert utf8_text(LATIN1).encode("utf-8")  # writable as UTF-8
    assert utf8_text("café/run\n1") == "café/run\n1"
    assert utf8_text("plain") == "plain"
    assert utf8_text("\ud800x") == "\\ud800x"  # a surrogate no file name gives


def test_first_few_names_how_many_more() -> None:
    from pipetopo.text import first_few

    assert first_few(["a", "b"], 3) == "a, b"
    assert first_few([1, 2, 3, 4, 5], 3) == "1, 2, 3 and 2 more"
