"""The command line's arguments (cli/args.py): numbers, integers, triples, directories and
field flags are checked where read; a bad one is a ModelError naming the flag, the value and
the range, which the command line prints as one line with exit status 2."""

from __future__ import annotations

import argparse

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ebvs_hybrid import load_scenario
from ebvs_hybrid.cli.args import Parser, field_flag, int_arg, out_dir, parse_number, scenario_from_args
from ebvs_hybrid.cli.main import main
from ebvs_hybrid.errors import EbvsError, ModelError
from ebvs_hybrid.scenario.fields import FIELD


@pytest.mark.parametrize("text", ["abc", "nan", "inf", "-inf", "2.5000001", "-0.1", ""])
def test_parse_number_names_the_flag_and_the_bounds(text):
    with pytest.raises(ModelError) as info:
        parse_number("--pixel-noise", text, 0.0, 2.5)
    e = info.value
    assert (e.field, e.value, e.allowed) == ("--pixel-noise", text, "a number in [0, 2.5]")
    assert str(e) == f"--pixel-noise: got {text!r}; allowed: a number in [0, 2.5]"


@given(st.floats(-10, 10, allow_nan=False))
def test_parse_number_accepts_exactly_the_closed_range(x):
    if -1.0 <= x <= 1.0:
        assert parse_number("--f", repr(x), -1.0, 1.0) == x
    else:
        with pytest.raises(ModelError):
            parse_number("--f", repr(x), -1.0, 1.0)
    assert parse_number("--f", None, -1.0, 1.0) is None


def test_int_arg_reads_integers_only_and_names_the_bounds():
    assert int_arg("--n", "7", 1) == 7 and int_arg("--n", " 7 ", 1) == 7 and int_arg("--n", 3, 0, 3) == 3
    assert int_arg("--seed", str(2**64 - 1), 0, 2**64 - 1) == 2**64 - 1  # no float on the way
    for text, lo, hi, allowed in (
        ("0", 1, None, "an integer >= 1"),
        ("1.5", 1, None, "an integer >= 1"),
        ("1e3", 1, None, "an integer >= 1"),
        ("0x10", 0, 99, "an integer in 0..99"),
        ("100", 0, 99, "an integer in 0..99"),
    ):
        with pytest.raises(ModelError) as info:
            int_arg("--n", text, lo, hi)
        assert (info.value.field, info.value.allowed) == ("--n", allowed)


def test_out_dir_and_field_flags(tmp_path):
    assert out_dir(None) is None and out_dir(str(tmp_path / "new")) == tmp_path / "new"
    f = tmp_path / "file"
    f.write_text("x")
    for bad, allowed in (("  ", "a directory path (not empty)"), (str(f), "a directory (it exists and is a file)")):
        with pytest.raises(ModelError) as info:
            out_dir(bad)
        assert (info.value.field, info.value.allowed) == ("--out", allowed)
    sc = load_scenario("paper-5.1")
    assert field_flag("--image-every", "3", "image_every", sc) == 3
    assert field_flag("--image-every", None, "image_every", sc) is None
    for text in ("0", "2.0", "x", "99999999999999999999"):
        with pytest.raises(ModelError) as info:
            field_flag("--image-every", text, "image_every", sc)
        assert info.value.field == "--image-every" and info.value.allowed == FIELD["image_every"].allowed(sc)


def test_scenario_from_args_applies_the_flags_and_checks_each():
    a = argparse.Namespace(
        scenario="paper-5.1", min_dwell="0", pixel_noise="1.5", noise_seed="12", emc_rotation_error="1,0,-2"
    )
    sc = scenario_from_args(a)
    assert sc.min_dwell == 0.0 and sc.uncertainty.pixel_noise_px == 1.5 and sc.uncertainty.noise_seed == 12
    assert sc.uncertainty.emc_rpy_error_deg == (1.0, 0.0, -2.0)
    for key, text, allowed in (
        ("emc_rotation_error", "1,2", "three comma-separated numbers in [-45, 45]"),
        ("emc_rotation_error", "1,2,90", "a number in [-45, 45]"),
        ("focal_error", "0.5", "a number in [-0.49, 0.49]"),
        ("noise_seed", "-1", f"an integer in 0..{2**64 - 1}"),
    ):
        with pytest.raises(ModelError) as info:
            scenario_from_args(argparse.Namespace(scenario="paper-5.1", **{key: text}))
        assert info.value.field == "--" + key.replace("_", "-") and info.value.allowed == allowed


def test_the_parser_raises_instead_of_exiting():
    p = Parser(prog="ebvs x")
    p.add_argument("--n", type=int)
    with pytest.raises(EbvsError, match=r"\(see 'ebvs x --help'\)$"):
        p.parse_args(["--n", "many"])


@pytest.mark.parametrize(
    "argv,start",
    [
        (["--pixel-noise", "60"], "ebvs: error: --pixel-noise: got '60'; allowed: a number in [0, 50]"),
        (["--noise-seed", "1.5"], "ebvs: error: --noise-seed: got '1.5'; allowed: an integer in 0.."),
        (["--emc-translation-error", "0,0"], "ebvs: error: --emc-translation-error: got '0,0'; allowed: three"),
    ],
)
def test_on_the_command_line_a_bad_flag_is_one_line_and_exit_2(capsys, argv, start):
    assert main(["simulate", "paper-5.1", *argv]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith(start) and len(err.strip().splitlines()) == 1
