"""`make generate`: derive every control law and write generated/.

Usage:
    python -m derive.generate            # rewrite generated/
    python -m derive.generate --out DIR  # write elsewhere (the golden test)
    python -m derive.generate --check    # regenerate to a temp dir, diff, exit 1 on change
"""
from __future__ import annotations

import argparse
import filecmp
import sys
import tempfile
import time
from pathlib import Path

from .codegen import generate
from .functions import all_functions
from .onboard import onboard_laws

REPO = Path(__file__).resolve().parent.parent
GENERATED = REPO / "generated"


def _files(root: Path):
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}


def differing_files(a: Path, b: Path):
    """Relative paths of files that differ between two generated directories (recursive)."""
    names = sorted(_files(a) | _files(b))
    return [n for n in names
            if not ((a / n).is_file() and (b / n).is_file()
                    and filecmp.cmp(a / n, b / n, shallow=False))]


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m derive.generate", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=GENERATED, help="output directory (default generated/)")
    ap.add_argument("--check", action="store_true", help="only report files that would change")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    print("deriving control laws (SymPy) ...", flush=True)
    specs = all_functions()
    onboard = onboard_laws()
    t1 = time.perf_counter()
    print(f"  {len(specs)} functions derived in {t1 - t0:.1f} s", flush=True)
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            generate(specs, Path(tmp), progress=lambda u: print(f"  generated {u}", flush=True),
                     onboard=onboard)
            diff = differing_files(GENERATED, Path(tmp))
        if diff:
            print("generated/ is out of date; run `make generate`. Differs: " + ", ".join(diff))
            return 1
        print("generated/ is up to date")
        return 0
    generate(specs, args.out, progress=lambda u: print(f"  generated {u}", flush=True),
             onboard=onboard)
    print(f"wrote {args.out} in {time.perf_counter() - t0:.1f} s total")
    return 0


if __name__ == "__main__":
    sys.exit(main())
