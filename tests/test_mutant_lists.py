"""The hand-planted mutants' lists (bench/mutants/*.txt, run by
bench/hand_mutants.sh) still apply to the code: each mutant's text occurs
exactly once in its file, as the script requires (it reports NOT APPLIED
otherwise and the mutant silently stops counting), and changes it."""
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LISTS = sorted((ROOT / "bench" / "mutants").glob("*.txt"))


def _mutants(path):
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if line and not line.startswith("#"):
            yield n, line


@pytest.mark.parametrize("path", LISTS, ids=[p.stem for p in LISTS])
def test_every_mutant_of_the_list_applies(path):
    assert LISTS, "no mutant lists found"
    problems = []
    for n, line in _mutants(path):
        parts = line.split("|")
        if len(parts) != 5:
            problems.append(f"line {n}: {len(parts)} fields, not 5 (name|file|text|replacement|tests)")
            continue
        name, file, old, new, tests = parts
        target = ROOT / file
        if not target.is_file():
            problems.append(f"{name}: no file {file}")
            continue
        text, old_text, new_text = target.read_text(), old.replace("\\n", "\n"), new.replace("\\n", "\n")
        if text.count(old_text) != 1:
            problems.append(f"{name}: its text occurs {text.count(old_text)} times in {file}, not once")
        if old_text == new_text:
            problems.append(f"{name}: the replacement changes nothing")
        words = tests.split()
        files = [w for i, w in enumerate(words) if not w.startswith("-") and (i == 0 or words[i - 1] != "-k")]
        if not files:
            problems.append(f"{name}: no tests named")
        for t in files:
            if not (ROOT / t.split("::")[0]).is_file():
                problems.append(f"{name}: no test file {t.split('::')[0]}")
    assert problems == []
