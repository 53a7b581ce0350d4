"""The world and the controller built with -fsanitize=address,undefined, flown
from raw struct images (tests/c/fly_raw.c): shared by the sanitized-flight tests."""
import subprocess

import pytest

from rotorloss.native import CSRC_DIR, generated_dir

GEN = generated_dir()
HARNESS = CSRC_DIR.parent.parent.parent / "tests" / "c" / "fly_raw.c"


def build_fly_raw(cc, exe):
    """Compile the harness with the world and the double controller under the
    sanitizers to ``exe`` (skips when the sanitizer runtime is missing), with
    the flight library's vector flags where the machine has them (the lanes'
    vector code sanitized too)."""
    from rotorloss.native import VECTOR_FLAGS, vector_build_supported
    vector = list(VECTOR_FLAGS) if vector_build_supported(cc) else []
    proc = subprocess.run([cc, "-std=c99", "-g", "-O1", *vector, "-fsanitize=address,undefined",
                           "-fno-sanitize-recover=all", f"-I{GEN / 'onboard' / 'double'}", f"-I{GEN}",
                           f"-I{CSRC_DIR}", str(HARNESS), str(CSRC_DIR / "rotorloss.c"),
                           str(CSRC_DIR / "world.c"), str(CSRC_DIR / "world_plant.c"), str(GEN / "plant.c"),
                           str(GEN / "onboard" / "double" / "rl_laws.c"), "-o", str(exe), "-lm"],
                          capture_output=True, text=True)
    if proc.returncode != 0 and "asan" in proc.stderr.lower():
        pytest.skip("no sanitizer runtime: " + proc.stderr.splitlines()[0])
    assert proc.returncode == 0, proc.stderr
    return exe


def world_config(sim, n_samples, **fields):
    """An rl_world_config for ``sim``'s true vehicle (RK4 at 0.5 ms, tilt limit
    1.2 rad, 1 s summary window) with ``fields`` set on top."""
    v = sim.true_vehicle
    W = sim._flight.structs["rl_world_config"]()
    W.params[:] = list(v.params)
    W.f_min, W.f_max, W.rate_limit, W.dt, W.steps_per_sample = v.f_min, v.f_max, v.rate_limit, 5e-4, 2
    W.n_samples, W.tilt_limit, W.window = n_samples, 1.2, 1.0
    for k, val in fields.items():
        if isinstance(val, (list, tuple)):
            getattr(W, k)[:len(val)] = list(val)
        else:
            setattr(W, k, val)
    return W


def fly(exe, tmp_path, sim, W, lanes=None):
    """Fly ``sim``'s design in world ``W`` -> (rows, status, declared rotor);
    ``lanes`` N: also N copies side by side -> (..., how many equal their own flight)."""
    (tmp_path / "design.bin").write_bytes(bytes(sim.onboard.struct))
    (tmp_path / "world.bin").write_bytes(bytes(W))
    proc = subprocess.run([str(exe), str(tmp_path / "design.bin"), str(tmp_path / "world.bin"),
                           *([str(lanes)] if lanes else [])],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout.split()
    head = tuple(int(v) for v in out[:3])
    if lanes:
        assert out[3] == "lanes", proc.stdout
        return head + (int(out[4]),)
    return head
