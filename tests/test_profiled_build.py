"""The profile-guided flight library (native.build_profiled_flight_library,
campaign/training.py): the same bits as the plain build, built only for a
campaign long enough to pay for it, and never in a campaign's way."""
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rotorloss import native
from rotorloss.campaign import training

ROOT = Path(__file__).resolve().parents[1]

# flights that are not the training's: another preset, seed and length, the detector
FLY = """
import hashlib, json, sys
from rotorloss import native
from rotorloss.campaign import dispersions as dsp
from rotorloss.campaign.dispersions import Dispersion
from rotorloss.campaign.flight import fly, fly_batch, simulate
from rotorloss.campaign.plan import Plan
d = {**dsp.load("tolerance20"), "detector": Dispersion("scenario", "detector", "constant", (1,))}
plan = Plan(scenarios=["failure"], rotors=[1, 2, 3, 4], n=2, seed=11, duration=12.0, dispersions=d)
specs = [plan.spec(k) for k in range(plan.n_flights)]
rows = [r for _, _, r in fly_batch(specs[:4])] + [fly(s) for s in specs[4:]]
for r in rows:
    r.pop("elapsed_s")
h = hashlib.sha256(json.dumps(rows, sort_keys=True).encode())
h.update(simulate(specs[1], log=True).log.tobytes())   # and one flight's full log, sample by sample
print(native.flight_library("double").library_path)
print(h.hexdigest())
"""


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A cache of its own, sharing the machine's designed inner loops (no synthesis here)."""
    real = native.cache_dir()
    mine = tmp_path / "cache"
    mine.mkdir()
    if (real / "designs").is_dir():
        (mine / "designs").symlink_to(real / "designs", target_is_directory=True)
    monkeypatch.setenv("ROTORLOSS_CACHE_DIR", str(mine))
    return mine


def _fly_with(library, cache):
    env = {**os.environ, "ROTORLOSS_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT / "runtime")}
    if library is not None:
        env[native.FLIGHT_LIBRARY_ENV] = str(library)
    p = subprocess.run([sys.executable, "-c", FLY], env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    path, digest = p.stdout.split()
    return Path(path), digest


@pytest.mark.skipif(native.find_compiler() is None, reason="needs the C compiler")
def test_the_profile_guided_build_flies_the_same_bits(cache):
    plain = native.build_flight_library(native.generated_dir(), native.find_compiler(), "double")
    built = native.build_profiled_flight_library(training.train)
    if built is None and "gcc" not in Path(native.find_compiler()).resolve().name:
        pytest.skip("the profile-guided build is GCC's (this compiler gave none)")
    assert built is not None and built.is_file() and built != plain
    assert native.profiled_flight_library_path() == built
    # from now on the cache's double build is the profile-guided one
    assert native.build_flight_library(native.generated_dir(), native.find_compiler(), "double") == built
    assert native.build_flight_library(native.generated_dir(), native.find_compiler(), "double",
                                       profiled=False) == plain
    assert built.read_bytes() != plain.read_bytes()
    got_plain, bits_plain = _fly_with(plain, cache)
    got_built, bits_built = _fly_with(None, cache)       # the cache's: the profiled one
    assert (got_plain, got_built) == (plain, built)
    assert bits_built == bits_plain


def test_a_training_that_fails_or_writes_no_profile_leaves_the_plain_build(cache):
    """...and is marked, so that the next long campaign does not build and
    train again (nor says it will); the mark has the entry's key."""
    trained = []
    assert native.build_profiled_flight_library(lambda lib: trained.append(lib) or False) is None
    path = native.profiled_flight_library_path()
    assert len(trained) == 1 and not path.exists() and native.profile_failed_path(path).exists()
    assert native.build_profiled_flight_library(lambda lib: trained.append(lib) or True) is None
    assert len(trained) == 1                                   # not tried again
    lines = []
    assert training.prepare([{"duration": 2 * training.BUILD_FROM_FLOWN_S}], say=lines.append) is None
    assert lines == []
    native.profile_failed_path(path).unlink()
    assert native.build_profiled_flight_library(lambda lib: True) is None   # flew nothing: no profile
    assert not path.exists()
    plain = native.build_flight_library(native.generated_dir(), native.find_compiler(), "double")
    assert "-profiled-" not in plain.name


def test_a_compiler_that_is_not_gcc_builds_none(cache, tmp_path, monkeypatch):
    """Clang's profiles need llvm-profdata and land in the working directory:
    only GCC builds it (told by the compiler's predefined macros)."""
    fake = tmp_path / "clang-like"
    fake.write_text('#!/bin/sh\nprintf "#define __GNUC__ 4\\n#define __clang__ 1\\n"\n')
    fake.chmod(0o755)
    assert native.is_gcc(native.find_compiler())
    assert not native.is_gcc(str(fake))
    monkeypatch.setenv("ROTORLOSS_CC", str(fake))
    trained = []
    assert native.build_profiled_flight_library(lambda lib: trained.append(lib) or True) is None
    assert trained == []


def test_an_interrupted_build_leaves_no_compiler_running(tmp_path):
    """native.run_group kills the whole group it started (a driver's cc1 too)
    when this process is interrupted or the time limit passes."""
    pidfile = tmp_path / "pid"
    with pytest.raises(subprocess.TimeoutExpired):
        native.run_group(["sh", "-c", f"sleep 30 & echo $! > {pidfile}; wait"], timeout=1.0)
    pid = int(pidfile.read_text())

    def alive():
        try:
            os.kill(pid, 0)
            with open(f"/proc/{pid}/stat") as f:
                return f.read().split(")")[-1].split()[0] != "Z"   # (a zombie: killed, not yet reaped)
        except (ProcessLookupError, FileNotFoundError):
            return False

    for _ in range(100):
        if not alive():
            break
        time.sleep(0.05)
    assert not alive(), "the grandchild outlived the interrupted call"


def test_a_local_campaign_prepares_it(tmp_path, monkeypatch):
    from rotorloss.campaign import dispersions as dsp
    from rotorloss.campaign.plan import Plan
    from rotorloss.campaign.runner import run_campaign
    asked = []
    monkeypatch.setattr(training, "prepare", lambda specs, say=None: asked.append(len(specs)))
    plan = Plan(scenarios=["outer"], rotors=[1], n=2, seed=3, duration=0.2, dispersions=dsp.load("ideal"))
    run_campaign(plan, tmp_path / "c", workers=1, progress=False, figures=False)
    assert asked == [2]


def test_a_damaged_profile_guided_entry_is_dropped(cache):
    path = native.profiled_flight_library_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"not a library")
    path.with_name(path.name + ".sha256").write_text("0" * 64 + "\n")
    got = native.build_flight_library(native.generated_dir(), native.find_compiler(), "double")
    assert "-profiled-" not in got.name and not path.exists()


def test_only_a_long_campaign_builds_it(cache, monkeypatch):
    """Below BUILD_FROM_FLOWN_S of flight the campaign flies the plain build;
    above it the build is made (here: recorded, not made); a build that
    raises leaves the plain one."""
    asked = []
    monkeypatch.setattr(native, "build_profiled_flight_library", lambda train, precision: asked.append(1))
    short = [{"duration": 60.0}] * int(training.BUILD_FROM_FLOWN_S // 60.0 - 1)
    assert training.prepare(short) is None and asked == []
    lines = []
    training.prepare(short + [{"duration": 120.0}], say=lines.append)
    assert asked == [1] and len(lines) == 1 and "once per machine" in lines[0]

    def broken(train, precision):
        raise OSError("read-only cache")
    monkeypatch.setattr(native, "build_profiled_flight_library", broken)
    assert training.prepare(short * 2) is None


def test_the_training_run_without_its_library_is_refused():
    env = {k: v for k, v in os.environ.items() if k != native.FLIGHT_LIBRARY_ENV}
    p = subprocess.run([sys.executable, "-m", "rotorloss.campaign.training"], env=env, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and native.FLIGHT_LIBRARY_ENV in p.stderr


def _gone(pid):
    try:
        os.kill(pid, 0)
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] == "Z"   # (a zombie: killed, not yet reaped)
    except (ProcessLookupError, FileNotFoundError):
        return True


def _wait_gone(pid):
    for _ in range(100):
        if _gone(pid):
            return True
        time.sleep(0.05)
    return _gone(pid)


def test_a_signal_kills_the_group_and_a_nested_group_with_it(tmp_path):
    """The signal path (SIGALRM's handler raising here, as SIGTERM's does in
    the command line), and a run_group inside what run_group started (a
    training run's own compile), which stays in the outer group."""
    import signal
    pidfile = tmp_path / "pid"

    def interrupted(signum, frame):
        raise KeyboardInterrupt
    old = signal.signal(signal.SIGALRM, interrupted)
    signal.setitimer(signal.ITIMER_REAL, 1.0)
    try:
        with pytest.raises(KeyboardInterrupt):
            native.run_group(["sh", "-c", f"sleep 30 & echo $! > {pidfile}; wait"])
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert _wait_gone(int(pidfile.read_text())), "the grandchild outlived the interrupted call"
    inner = (f"from rotorloss.native import run_group; "
             f"run_group(['sh', '-c', 'sleep 30 & echo $! > {pidfile}; wait'])")
    pidfile.unlink()
    with pytest.raises(subprocess.TimeoutExpired):
        native.run_group([sys.executable, "-c", inner], timeout=3.0,
                         env={**os.environ, "PYTHONPATH": str(ROOT / "runtime")})
    assert _wait_gone(int(pidfile.read_text())), "the nested group's process outlived the outer one"


def test_the_training_runs_in_the_builds_directory(monkeypatch):
    seen = {}

    def run_group(cmd, **kw):
        seen.update(kw, cmd=cmd)
        return subprocess.CompletedProcess(cmd, 0, b"", b"")
    monkeypatch.setattr(native, "run_group", run_group)
    assert training.train(Path("/some/build/lib.so"))
    assert seen.get("cwd") == "/some/build" and seen["env"][native.FLIGHT_LIBRARY_ENV] == "/some/build/lib.so"
    assert seen["cmd"][1:] == ["-m", "rotorloss.campaign.training"]


def test_an_entry_without_its_digest_is_left_while_young_and_dropped_when_old(cache, monkeypatch):
    """The digest is published before the library (so a reader never drops a
    builder's fresh entry); one without it for ORPHAN_AFTER_S is damaged."""
    order = []
    real_replace = os.replace
    monkeypatch.setattr(native.os, "replace", lambda a, b: (order.append(Path(b).name), real_replace(a, b)))
    out = native.profiled_flight_library_path()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / "t"
    tmp.mkdir()
    (tmp / "lib.so").write_bytes(b"library")
    native._store(tmp, tmp / "lib.so", out)
    assert order == [out.name + ".sha256", out.name]
    monkeypatch.setattr(native.os, "replace", real_replace)
    out.with_name(out.name + ".sha256").unlink()                      # an orphan, young
    plain = native.build_flight_library(native.generated_dir(), native.find_compiler(), "double")
    assert "-profiled-" not in plain.name and out.exists()
    asked = []
    monkeypatch.setattr(native, "build_profiled_flight_library", lambda train, precision: asked.append(1))
    assert training.prepare([{"duration": 2 * training.BUILD_FROM_FLOWN_S}]) is None and asked == [1]
    old = time.time() - 2 * native.ORPHAN_AFTER_S
    os.utime(out, (old, old))                                          # ... and old
    native.build_flight_library(native.generated_dir(), native.find_compiler(), "double")
    assert not out.exists()
