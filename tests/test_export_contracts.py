"""`rotorloss export`'s documented defaults and refusals, without compiling a bundle.

Expected values come from what users are told: the command's help ("default
1000" Hz, "default float"), README's `rotorloss export ... --rate 1000`, and the
rule that a refusal names its real reason (docs/guarantees.md: one line, exit 2).
"""
import json
import math

import pytest

from rotorloss.cli import build_parser
from rotorloss.cliargs import UsageError
from rotorloss.export import MANIFEST, ExportError, export_bundle


def test_cli_defaults_are_the_documented_ones():
    args = build_parser().parse_args(["export", "--out", "bundle"])
    assert args.rate == 1000.0 and args.precision == "float"


def test_rate_option_takes_simulates_documented_range():
    """The option takes simulate's range, 1-100,000 Hz (a bundle simulate could
    not fly is refused); the 10x crossover rule inside it is the design's."""
    def rate(text):   # the option as the command line parses it
        return build_parser().parse_args(["export", f"--rate={text}", "--out", "bundle"]).rate
    assert rate("1") == 1.0 and rate("1e5") == 1e5 and rate("250.5") == 250.5
    for bad in ("0.999", "100001", "1e6", "0", "-1", "nan", "inf", "fast", "1_000"):
        with pytest.raises(UsageError, match="--rate must be"):
            rate(bad)


@pytest.mark.parametrize("rate", [math.nan, math.inf, 0.0, -1000.0, "1000", None])
def test_export_refuses_a_rate_that_is_not_a_positive_number(tmp_path, rate):
    out = tmp_path / "bundle"
    with pytest.raises(ExportError, match="positive number of Hz"):
        export_bundle(out, rate_hz=rate)
    assert not out.exists()


def test_a_rate_too_slow_for_the_design_is_refused_for_that_reason(tmp_path):
    """1 Hz is a positive rate, so the export's own check passes it; the design
    refuses it, naming the 10x-crossover rule."""
    out = tmp_path / "bundle"
    with pytest.raises(ValueError, match="slower than 10x the crossover"):
        export_bundle(out, rate_hz=1.0, precision="double")
    assert not out.exists()


def test_default_rate_of_the_python_api_is_1_khz(tmp_path):
    out = export_bundle(tmp_path / "bundle", precision="double")
    assert json.loads((out / MANIFEST).read_text())["rate_hz"] == 1000.0


@pytest.mark.parametrize("precision,fmt", [("double", "%.17g"), ("float", "%.9g")])
def test_bundle_directory_and_real_format(tmp_path, precision, fmt):
    """The bundle directory gets the permissions of a directory made with mkdir
    (not mkdtemp's 0700), and rl_design.c names the format its reals are printed
    in: 17 significant digits round-trip a double, 9 a float."""
    import os
    import re
    out = export_bundle(tmp_path / "bundle", precision=precision)
    ref = tmp_path / "made_by_mkdir"
    os.mkdir(ref)
    assert (out.stat().st_mode & 0o7777) == (ref.stat().st_mode & 0o7777)
    text = (out / "rl_design.c").read_text()
    assert f"read back exactly ({fmt}" in text
    literals = re.findall(r"=\s*(-?\d[\d.eE+-]*f?)\s*[,}]", text)
    assert literals and all(lit.endswith("f") for lit in literals if "." in lit or "e" in lit) \
        == (precision == "float")
