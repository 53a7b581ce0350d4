"""What the command line guards beyond one command's inputs: an --out that
holds the current directory or rotorloss's own files, the firmware bundle's
directory (empty name, foreign files, rate range), input files past their
size bound, the permissions of what is written, and the terminal's report
of values a flight did not reach."""
from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from rotorloss.cli import main
from test_cli_robustness import QUICK, SIM, run

ROOT = Path(__file__).resolve().parents[1]


def _tree(d):
    return sorted((str(p.relative_to(d)), p.read_bytes() if p.is_file() else None) for p in d.rglob("*"))


# -- an --out that would replace what the command runs in or from -------------------

def test_force_refuses_an_out_that_holds_the_current_directory(tmp_path, capsys, monkeypatch):
    (tmp_path / "precious.txt").write_text("mine\n")
    (tmp_path / "sub").mkdir()
    before = _tree(tmp_path)
    monkeypatch.chdir(tmp_path / "sub")
    for out in (tmp_path, tmp_path / "sub"):
        code, _, err = run([*SIM, "--scenario", "inner", *QUICK, "--out", str(out), "--force"], capsys)
        assert code == 2 and err.count("\n") == 1 and "holds the current directory" in err, err
    assert _tree(tmp_path) == before


def test_force_refuses_an_out_that_holds_rotorloss_itself(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    from rotorloss import outputs
    from rotorloss.native import PACKAGE_DIR

    def never(tmp, out, force):   # should the guard break, the checkout is not replaced all the same
        raise RuntimeError(f"would have replaced {out}")
    monkeypatch.setattr(outputs, "_commit", never)
    for out, what in ((PACKAGE_DIR, "holds rotorloss itself"), (PACKAGE_DIR.parent, "holds rotorloss itself"),
                      (ROOT / "generated", "holds rotorloss's generated laws"),
                      (PACKAGE_DIR / "presets", "lies inside rotorloss itself"),
                      (ROOT / "generated" / "onboard", "lies inside rotorloss's generated laws")):
        code, _, err = run(["design", "--failed-rotor", "1", "--out", str(out), "--force"], capsys)
        assert code == 2 and err.count("\n") == 1 and what in err, err
    assert (PACKAGE_DIR / "cli.py").is_file() and (ROOT / "generated" / "manifest.json").is_file()
    assert (PACKAGE_DIR / "presets" / "tolerance10.toml").is_file()


def test_force_refuses_the_generated_laws_named_by_the_environment(tmp_path, capsys, monkeypatch):
    import shutil
    from rotorloss import outputs
    gen = tmp_path / "gen"
    shutil.copytree(ROOT / "generated", gen)
    monkeypatch.setenv("ROTORLOSS_GENERATED_DIR", str(gen))
    monkeypatch.setattr(outputs, "_commit", lambda *a: (_ for _ in ()).throw(RuntimeError("replaced")))
    code, _, err = run([*SIM, "--scenario", "inner", *QUICK, "--out", str(gen), "--force"], capsys)
    assert code == 2 and "generated laws" in err, err
    assert (gen / "manifest.json").is_file()


# -- the firmware bundle's directory ---------------------------------------------------

@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    d = tmp_path_factory.mktemp("bundle") / "b"
    assert main(["export", "--out", str(d)]) == 0
    return d


def test_export_refuses_an_empty_out_and_touches_nothing(bundle, capsys, monkeypatch):
    before = _tree(bundle)
    monkeypatch.chdir(bundle)
    code, _, err = run(["export", "--out", ""], capsys)
    assert code == 2 and err.strip() == "rotorloss: error: --out must not be empty"
    assert _tree(bundle) == before


def test_export_replaces_a_bundle_only_when_it_holds_its_own_files(bundle, capsys):
    (bundle / "my_main.c").write_text("int main(void) { return 0; }\n")
    before = _tree(bundle)
    code, _, err = run(["export", "--rate", "500", "--out", str(bundle)], capsys)
    assert code == 2 and err.count("\n") == 1 and "my_main.c" in err, err
    assert _tree(bundle) == before
    (bundle / "my_main.c").unlink()
    example = bundle / "example.c"
    mine = example.read_bytes()
    example.write_bytes(mine + b"/* my change */\n")   # a bundle file edited: not replaced silently
    code, _, err = run(["export", "--rate", "500", "--out", str(bundle)], capsys)
    assert code == 2 and "changed since it was written (example.c)" in err, err
    assert example.read_bytes().endswith(b"/* my change */\n")
    example.write_bytes(mine)
    (bundle / "build").mkdir(exist_ok=True)   # what its own `make test` leaves
    (bundle / "build" / "example").write_bytes(b"\x7fELF")
    code, out, err = run(["export", "--rate", "500", "--out", str(bundle)], capsys)
    assert code == 0, err
    assert "500 Hz" in out and not (bundle / "build").exists()
    assert '"rate_hz": 500.0' in (bundle / "bundle.json").read_text()
    assert not [p for p in bundle.parent.iterdir() if p.name.startswith(".")]   # no stage left


@pytest.mark.parametrize("rate", ["1e6", "0.5", "1e300", "1e-300"])
def test_export_refuses_a_rate_outside_the_documented_range(tmp_path, capsys, rate):
    code, _, err = run(["export", "--rate", rate, "--out", str(tmp_path / "b")], capsys)
    assert code == 2 and err.count("\n") == 1 and "within [1, 100000] Hz" in err, err
    assert not (tmp_path / "b").exists()


# -- input files past their size bound ---------------------------------------------------

def test_a_world_file_past_1_mib_is_refused_not_cut(tmp_path, capsys):
    world = tmp_path / "w.toml"
    world.write_text("#" + "x" * (1 << 20) + "\ntau_motor = 5\n")   # a key past the bound, out of range
    code, _, err = run([*SIM, "--scenario", "inner", *QUICK, "--world", str(world),
                        "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and err.count("\n") == 1 and "larger than 1 MiB" in err, err
    assert not (tmp_path / "o").exists()


def test_a_dispersion_file_past_1_mib_is_refused(tmp_path):
    from rotorloss.campaign import dispersions as dsp
    f = tmp_path / "d.toml"
    f.write_text("#" + "x" * (1 << 20) + "\n[vehicle]\nm = 0.5\n")
    with pytest.raises(dsp.DispersionError, match="larger than 1 MiB"):
        dsp.load(f)
    f.write_text("[vehicle]\nm = { rel_uniform = 0.1 }\n")
    assert dsp.load(f)["m"].form == "rel_uniform"


# -- what is written is readable as the umask says ------------------------------------------

@pytest.mark.parametrize("umask, file_mode, dir_mode", [(0o022, 0o644, 0o755), (0o077, 0o600, 0o700)])
def test_outputs_follow_the_umask(tmp_path, umask, file_mode, dir_mode):
    out = tmp_path / "o"
    code = ("import os, sys; os.umask(%d); from rotorloss.cli import main; "
            "sys.exit(main(sys.argv[1:]))" % umask)
    p = subprocess.run([sys.executable, "-c", code, *SIM, "--scenario", "inner", "--duration", "0.05",
                        "--out", str(out)], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    modes = {stat.S_IMODE(q.stat().st_mode) for q in out.rglob("*") if q.is_file()}
    assert modes == {file_mode}, (oct(umask), [oct(m) for m in modes])
    assert stat.S_IMODE(out.stat().st_mode) == dir_mode


# -- the terminal's report -----------------------------------------------------------

def test_the_report_says_never_not_none(tmp_path, capsys):
    code, out, _ = run([*SIM, "--scenario", "outer", "--duration", "0.2", "--no-plots",
                        "--out", str(tmp_path / "o")], capsys)
    assert code in (0, 3)
    assert "None" not in out and "settling to 0.05 m: never" in out, out


def test_the_healthy_report_names_no_failed_rotor(tmp_path, capsys):
    code, out, _ = run(["simulate", "--scenario", "healthy", "--duration", "0.2", "--no-plots",
                        "--out", str(tmp_path / "o")], capsys)
    assert code == 0
    first = out.splitlines()[0]
    assert first.startswith("healthy scenario") and "failed" not in first and "r_bar" not in first, first


def test_the_four_inner_flights_table_shows_what_they_do_not_have_as_a_dash(tmp_path, capsys):
    code, out, _ = run(["simulate", "--failed-rotor", "all", "--scenario", "inner", "--duration", "0.1",
                        "--no-plots", "--out", str(tmp_path / "o")], capsys)
    assert code in (0, 3)
    header = next(line for line in out.splitlines() if "alt lost m" in line)
    rows = [line.split() for line in out.splitlines()[out.splitlines().index(header) + 1:][:4]]
    assert len(rows) == 4 and all(r[4] == "-" and r[5] == "-" for r in rows), out


# -- what simulate parses --------------------------------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["--failed-rotor", "1", "--failed-rotor", "2", "--duration", "0.05"], "--failed-rotor is given twice"),
    (["--failed-rotor", "2", "--duration", "0.5", "--duration", "0.05"], "--duration is given twice"),
    (["--failed-rotor", "2", "--no-plots", "--no-plots", "--duration", "0.05"], "--no-plots is given twice"),
    (["--failed-rotor", "2", "--scenario", "outer", "--target", "1_0,0,1", "--duration", "0.05"],
     "--target must be X,Y,Z"),
    (["--failed-rotor", "2", "--scenario", "outer", "--target", "\uff11,0,1", "--duration", "0.05"],
     "--target must be X,Y,Z"),
    (["--failed-rotor", "2", "--duration", "1_0"], "--duration must be a number"),
    (["--failed-rotor", "2", "--scenario", "outer", "--initial", "x=1_0", "--duration", "0.05"],
     "--initial values must be numbers"),
])
def test_simulate_refuses_repeated_options_and_numbers_written_otherwise(tmp_path, capsys, argv, message):
    code, _, err = run(["simulate", *argv, "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "o").exists()


def test_simulate_takes_plain_numbers_in_every_written_form(tmp_path, capsys):
    for i, target in enumerate(("10,0,1", "1e1,-0.5,.5", "+3.,0,1E0")):
        code, _, err = run(["simulate", "--failed-rotor", "2", "--scenario", "outer", "--target", target,
                            *QUICK, "--out", str(tmp_path / f"o{i}")], capsys)
        assert code in (0, 3), err


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "outer", "--target", "10000.001,0,1"], "x = 10000.001 m is outside"),
    (["--duration", "86400.0001"], "got 86400.0001"),
    (["--scenario", "outer", "--initial", "vx=100.0000001"], "vx = 100.0000001 m/s is outside"),
])
def test_a_refused_value_is_shown_as_given_not_rounded(tmp_path, capsys, argv, message):
    code, _, err = run(["simulate", "--failed-rotor", "2", *argv, "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and message in err, err


def test_a_target_of_minus_zero_is_zero(tmp_path, capsys):
    import json
    code, out, _ = run(["simulate", "--failed-rotor", "2", "--scenario", "outer", "--target", "-0,-0,1",
                        *QUICK, "--out", str(tmp_path / "o")], capsys)
    assert code in (0, 3) and "[0.0, 0.0, 1.0]" in out
    text = (tmp_path / "o" / "summary.json").read_text()
    assert "-0.0" not in text and json.loads(text)["target"] == [0.0, 0.0, 1.0]


def test_design_records_the_rate_and_the_vehicle_it_was_made_for(tmp_path, capsys):
    import json
    reps = {}
    for rate, fmax in ((300, None), (1000, 4.0)):
        out = tmp_path / f"d{rate}"
        argv = ["design", "--failed-rotor", "2", "--rate", str(rate), "--out", str(out)]
        if fmax is not None:
            argv += ["--f-max", str(fmax)]
        code, _, err = run(argv, capsys)
        assert code == 0, err
        reps[rate] = json.loads((out / "design.json").read_text())
    assert reps[300]["rate_hz"] == 300 and reps[1000]["rate_hz"] == 1000
    assert reps[1000]["vehicle"]["f_max"] == 4.0 and reps[300]["vehicle"]["f_max"] != 4.0
    assert reps[300]["vehicle"]["m"] == reps[1000]["vehicle"]["m"]
