#!/bin/bash
# Hand-planted mutants of the hover-spin schedule and the descent profile
# (csrc/rotorloss.c): each is applied to a copy of the last commit, and the
# schedule's tests run against it.  Usage: bash bench/schedule_mutants.sh
# (docs/testing.md lists the mutants and what kills them).
set -u
cd "$(git rev-parse --show-toplevel)"
PY="$(pwd)/.venv/bin/python"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
muts=(
's/    m = 2 \* k;/    m = 2 * k + 1;/'
's/  for (i = 0; i < in->nks; ++i) ctl->ks_x\[i\] = x\[i\];/  (void)x;/'
's/  k_law = d->k_sched + ctl->sched \* RL_LAW_NK;/  k_law = d->k;/'
's/  r_bar = in->sched_r_bar\[ctl->sched\];/  r_bar = in->r_bar;/'
's/    if (d->descent_accel > RL_C(0.0) \&\& e\[2\] < RL_C(0.0)/    if (d->descent_accel > RL_C(0.0) \&\& e[2] > RL_C(0.0)/'
's/  } else if (k > 0 \&\& rho < d->sched_down\[k\]) {/  } else if (k > 0 \&\& rho > d->sched_down[k]) {/'
's/    schedule(ctl, in); \/\* between outer samples/    if (0) schedule(ctl, in); \/* between outer samples/'
's/  ctl->sched = ctl->design->sched_home;/  ctl->sched = 0;/'
's/    m = 2 \* k - 1;/    m = 2 * k - 2;/'
's/    if (d->outer_every == 1 \&\& d->nsched > 1) schedule(ctl, in);/    (void)0;/'
's/    if (!(d->sched_down\[i + 1\] < d->sched_up\[i\])) return RL_ERR_ARG;/    (void)0;/'
)
killed=0
for m in "${muts[@]}"; do
  rm -rf "$WORK/m" && mkdir "$WORK/m" && git archive HEAD | tar -x -C "$WORK/m"
  sed -i "$m" "$WORK/m"/runtime/rotorloss/csrc/rotorloss.c
  if git show HEAD:runtime/rotorloss/csrc/rotorloss.c | diff -q "$WORK/m"/runtime/rotorloss/csrc/rotorloss.c - >/dev/null; then echo "NOT APPLIED: $m"; continue; fi
  out=$(cd "$WORK/m" && PYTHONPATH="$WORK/m"/runtime ROTORLOSS_CACHE_DIR="$WORK/m"/.cache timeout 600 "$PY" -m pytest -x -q -p no:cacheprovider tests/test_schedule.py tests/test_realization.py tests/test_anti_windup.py 2>&1 | tail -1)
  case "$out" in *failed*|*error*) killed=$((killed + 1)); verdict=killed ;; *) verdict=SURVIVED ;; esac
  echo "$verdict: $m => $out"
done
echo "$killed of ${#muts[@]} mutants killed"
