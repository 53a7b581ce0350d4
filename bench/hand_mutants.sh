#!/bin/bash
# Hand-planted mutants from a list (bench/mutants/*.txt): each line
# `name|file|text|replacement|tests` replaces the one occurrence of `text`
# (\n: a newline) in `file` of a copy of the last commit, and runs `tests`
# against that copy; a mutant must fail them by an assertion.
# Usage: bash bench/hand_mutants.sh bench/mutants/pitch_frame.txt
# (docs/testing.md lists the mutants and what kills them).
set -u
LIST="$(realpath "${1:?usage: bash bench/hand_mutants.sh LIST}")"
cd "$(git rev-parse --show-toplevel)"
PY="$(pwd)/.venv/bin/python"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
killed=0
total=0
while IFS= read -r m; do
  case "$m" in ''|'#'*) continue ;; esac
  total=$((total + 1))
  IFS='|' read -r name file old new tests <<< "$m"
  rm -rf "$WORK/m" && mkdir "$WORK/m" && git archive HEAD | tar -x -C "$WORK/m"
  if ! "$PY" - "$WORK/m/$file" "$old" "$new" <<'PY'
import sys
p, a, b = sys.argv[1], sys.argv[2].replace("\\n", "\n"), sys.argv[3].replace("\\n", "\n")
s = open(p).read()
if s.count(a) != 1:
    sys.exit(1)
open(p, "w").write(s.replace(a, b))
PY
  then echo "NOT APPLIED: $name"; continue; fi
  # shellcheck disable=SC2086
  out=$(cd "$WORK/m" && PYTHONPATH="$WORK/m"/runtime ROTORLOSS_CACHE_DIR="$WORK/m"/.cache timeout 900 "$PY" -m pytest -x -q -p no:cacheprovider $tests 2>&1)
  if echo "$out" | grep -q "^E .*assert\|AssertionError\|DID NOT RAISE\|Regex pattern did not match"; then
    killed=$((killed + 1)); verdict=killed
  elif echo "$out" | tail -1 | grep -q "failed\|error"; then verdict="failed, but not by an assertion"
  else verdict=SURVIVED; fi
  echo "$verdict: $name"
done < "$LIST"
echo "$killed of $total killed"
