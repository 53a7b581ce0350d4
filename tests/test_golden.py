"""Golden test: regenerating generated/ gives byte-identical files.

To accept an intended change:  make generate   (or: pytest tests/test_golden.py --update-golden)
"""
import os
import subprocess
import sys

from conftest import REPO


def test_regenerate_and_diff(tmp_path, request):
    from derive.generate import GENERATED, differing_files
    update = request.config.getoption("--update-golden")
    out = GENERATED if update else tmp_path / "generated"
    env = {**os.environ, "PYTHONHASHSEED": "12345"}  # a different seed than `make generate`
    subprocess.run([sys.executable, "-m", "derive.generate", "--out", str(out)],
                   cwd=REPO, env=env, check=True, capture_output=True, text=True)
    if update:
        return
    diff = differing_files(GENERATED, out)
    assert not diff, (f"generated/ differs from a fresh `make generate` in {diff}; "
                      "run `make generate` (or pytest --update-golden) and commit generated/")


def test_manifest_hash_matches_derive():
    import json
    from derive.codegen import derive_hash
    manifest = json.loads((REPO / "generated" / "manifest.json").read_text())
    assert manifest["derive_hash"]["digest"] == derive_hash(), "derive/ changed: run `make generate`"
