#!/bin/bash
# Hand-planted mutants of the flight conditions at the failure: the healthy
# law's climb and descent limits, the acceleration feedforward
# (rl_set_feedforward), the banked manoeuvre's start and its metric,
# and the documented horizontal bandwidth.  Each is applied to a copy of
# the last commit and the tests that guard it run against it; a mutant
# must fail them by an assertion.  Usage: bash bench/flight_condition_mutants.sh
# (docs/testing.md lists the mutants and what kills them).
set -u
cd "$(git rev-parse --show-toplevel)"
PY="$(pwd)/.venv/bin/python"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
# name | file | text | replacement | tests
muts=(
'climb and descent limits swapped|runtime/rotorloss/csrc/rotorloss.c|? d->v_up_healthy : d->v_down_healthy|? d->v_down_healthy : d->v_up_healthy|tests/test_climb.py'
'feedforward kept after the hand-over|runtime/rotorloss/csrc/rotorloss.c|  memset(ctl->acc_ff, 0, sizeof ctl->acc_ff);\n||tests/test_controller_contracts.py tests/test_manoeuvre.py'
'feedforward y with the wrong sign|runtime/rotorloss/csrc/rotorloss.c|&sy) + ctl->acc_ff[1];|&sy) - ctl->acc_ff[1];|tests/test_controller_contracts.py tests/test_manoeuvre.py'
'the world never sends the acceleration|runtime/rotorloss/csrc/world.c|      for (i = 0; i < 3; ++i) ff_a[i] = (rl_real)w->accel[i];\n||tests/test_manoeuvre.py'
'the climb rate not fed forward|runtime/rotorloss/csrc/world.c|          for (i = 0; i < 3; ++i) ff_v[i] = (rl_real)w->ramp_rate[i];\n||tests/test_climb.py'
'the vertical acceleration feedforward dropped|runtime/rotorloss/csrc/rotorloss.c|                    &sz) + ctl->acc_ff[2];|                    &sz);|tests/test_controller_contracts.py'
'the climb limit chosen by the position error alone|runtime/rotorloss/csrc/rotorloss.c|d->pv_alt * e[2] + ctl->vel_ff[2] > RL_C(0.0)|e[2] > RL_C(0.0)|tests/test_climb.py tests/test_controller_contracts.py'
'tilt_at_fail not taken at the failure|runtime/rotorloss/csrc/world.c|  sm->tilt_at_fail = acos(cos(x[0]) * cos(x[1]));\n|  sm->tilt_at_fail = 0.0;\n|tests/test_manoeuvre.py'
'the manoeuvre start without the attitude lag|runtime/rotorloss/campaign/flight.py|np.exp(c * t) * (1.0 - (1.0 + w * t) * np.exp(-w * t))|np.exp(c * t)|tests/test_manoeuvre.py'
'the horizontal bandwidth back at 0.25 rad/s|runtime/rotorloss/outer_design.py|    w_xy: float = 0.2 |    w_xy: float = 0.25 |tests/test_documented_defaults.py'
'--controller fixed climbing at 3 m/s|runtime/rotorloss/outer_design.py|OuterLoopDesign.fixed(), NominalDesign.fixed()|OuterLoopDesign.fixed(), NominalDesign()|tests/test_climb.py'
)
killed=0
for m in "${muts[@]}"; do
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
done
echo "$killed of ${#muts[@]} killed"
