"""The one exception type and its one-line messages (errors.py): printable / one_line escape
what a terminal would interpret, checked against unicodedata's categories."""

from __future__ import annotations

import pickle
import unicodedata

from hypothesis import given
from hypothesis import strategies as st

from ebvs_hybrid.errors import EbvsError, ModelError, VVSError, one_line, printable

ESCAPED = {"Cc", "Cf", "Cs", "Zl", "Zp"}


def test_control_bidi_and_surrogates_are_escaped():
    assert printable("a\x1b[31mb") == "a\\x1b[31mb"  # the escape that starts a terminal sequence
    assert printable("x\u202ey\u2066z") == "x\\u202ey\\u2066z"  # bidi override and isolate
    assert printable("\ud800") == "\\ud800"  # a lone surrogate
    assert printable("tab\there\x7f") == "tab\\there\\x7f"
    assert printable("é ü 漢字 🙂 -> ok") == "é ü 漢字 🙂 -> ok"  # printable text is kept
    assert printable(42) == "42"
    assert one_line("a\nb\r\nc\u2028d\x85e") == "a b c d e"
    assert one_line("a\n\x1b]0;title\x07") == "a \\x1b]0;title\\x07"


@given(st.text(st.characters(exclude_categories=()), max_size=40))
def test_printable_keeps_or_escapes_each_character_by_its_category(text):
    out = printable(text)
    assert all(unicodedata.category(ch) not in ESCAPED for ch in out)
    for ch in text:
        if unicodedata.category(ch) in ESCAPED:
            assert ch.encode("unicode_escape", "backslashreplace").decode("ascii") in out
    if all(unicodedata.category(ch) not in ESCAPED for ch in text):
        assert out == text
    line = one_line(text)
    assert len(line.splitlines()) <= 1 and all(unicodedata.category(ch) not in ESCAPED for ch in line)


def test_model_error_message_form():
    e = ModelError("control.lambda", -1, "a number > 0")
    assert isinstance(e, EbvsError) and isinstance(e, ValueError)
    assert str(e) == "control.lambda: got -1; allowed: a number > 0"
    assert (e.field, e.value, e.allowed) == ("control.lambda", -1, "a number > 0")
    long = ModelError("x", "a" * 500, "b")
    assert str(long).startswith("x: got 'aaa") and "...; allowed: b" in str(long) and len(str(long)) < 120
    huge = ModelError("n", 10**5000, "an integer")  # beyond the int repr limit
    assert str(huge) == "n: got <int too large to show>; allowed: an integer"
    odd = ModelError("a\nb", "v\x1b[2J", "c\nd")  # a key from a file with a line break
    assert "\n" not in str(odd) and "\x1b" not in str(odd) and str(odd).startswith("'a\\nb': got ")
    again = pickle.loads(pickle.dumps(e))  # a worker's error reaches the parent unchanged
    assert type(again) is ModelError and str(again) == str(e) and again.value == -1
    assert issubclass(VVSError, EbvsError)
