"""`simulate --failed-rotor all`: the four failure cases side by side."""
import json
import subprocess
import sys

import numpy as np


def test_all_rotors_write_four_complete_folders_and_the_page(tmp_path):
    out = tmp_path / "all"
    p = subprocess.run([sys.executable, "-m", "rotorloss.cli", "simulate", "--failed-rotor", "all",
                        "--scenario", "failure", "--duration", "4", "--out", str(out)],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(summary["rotors"]) == ["1", "2", "3", "4"]
    for j in (1, 2, 3, 4):
        d = out / f"rotor{j}"
        s = json.loads((d / "summary.json").read_text())
        assert s["failed_rotor"] == j and s["declared_rotor"] == j       # each case its own rotor
        rows = np.loadtxt(d / "trajectory.csv", delimiter=",", skiprows=1)
        assert rows.shape[0] == 4001 and np.all(np.isfinite(rows))
        assert (d / "overview.png").stat().st_size > 10_000
        assert summary["rotors"][str(j)] == s
    assert (out / "comparison.png").stat().st_size > 20_000 and (out / "comparison.svg").is_file()
    # the table on stdout: one line per rotor
    table = [ln for ln in p.stdout.splitlines() if ln.split()[:1] in (["1"], ["2"], ["3"], ["4"])]
    assert len(table) == 4


def test_animate_writes_a_playable_gif_with_the_expected_frames(tmp_path):
    from PIL import Image
    from rotorloss.outputs import animation_frames
    out = tmp_path / "anim"
    p = subprocess.run([sys.executable, "-m", "rotorloss.cli", "simulate", "--failed-rotor", "3",
                        "--scenario", "failure", "--duration", "6", "--no-plots", "--animate",
                        "--out", str(out)], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    t = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1, usecols=0)
    # real speed within 2 s of the failure at 2 s (0..4 s: 40 frames at 10 fps), 8x after
    expected = len(animation_frames(t, 2.0))
    assert 40 < expected < 60
    im = Image.open(out / "flight.gif")
    assert im.format == "GIF" and im.n_frames == expected
    im.seek(im.n_frames - 1)          # every frame decodes
    assert im.size[0] > 400
