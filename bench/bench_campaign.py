"""Campaign throughput: flights per second of sixty-second failure flights.

Prints, side by side in one run: one flight through the full-log path (the
per-sample log shipped to Python and reduced there), one through the
metrics-only path (the world's on-the-fly summary), and RL_LANES flights
side by side in the world's lanes (``flight.fly_batch``), all in this
process (medians of 7); then a whole campaign of N flights on W local
workers, first with the flights in lanes (the campaign's default) and then
one flight at a time (``lanes=1``), and where the machine has the
profile-guided flight library (built first when the cache has none:
campaign/training.py) once more in lanes on the plain build, interleaved
``--repeats`` times (wall
time from start to the stored last flight, worker start-up included, and
the workers' CPU time, which other jobs on the machine disturb less; then
the outputs: CSV, summary, figures).

Usage: python bench/bench_campaign.py [--n 1000] [--workers 2] [--preset tolerance10]
       python bench/bench_campaign.py --profile-flight K   # one flight, for a profiler
(``--profile-flight K`` flies flight K of the same plan once, metrics only,
and exits: e.g. ``valgrind --tool=callgrind python bench/bench_campaign.py
--profile-flight 0``, whose flight thread is start_thread's inclusive count.)
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path


def noop(spec):
    """A flight that does nothing: what the pool and the store cost per flight."""
    return {"status": "ok", "success": True, "metrics": {}}


def _machinery(specs, workers, out):
    """Wall time of the pool and the per-flight commits alone (no-op flights)."""
    from rotorloss.campaign.pool import run_local
    from rotorloss.campaign.store import Store
    t0 = time.perf_counter()
    with Store(out, create=True) as st:
        for spec, row, err, _ in run_local(specs, workers, fn=f"{Path(__file__).stem}:noop"):
            st.record(spec, row=row, error=err)
    return time.perf_counter() - t0


def _rows(flights):
    """A campaign's stored rows without their timings (for the same-rows check)."""
    drop = lambda r: {k: v for k, v in r.items() if k != "elapsed_s"}
    return [(f["flight"], f["status"], f["error"], repr(drop(f["result"]))) for f in flights]


def _median_time(fn, repeats=7):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="flights in the campaign (over the 4 rotors)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--preset", default="tolerance10")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeats", type=int, default=1, help="campaign pairs (lanes, one at a time), interleaved")
    ap.add_argument("--profile-flight", type=int, metavar="K", help="fly flight K once and exit")
    args = ap.parse_args(argv)

    from rotorloss.campaign import dispersions as dsp
    from rotorloss.campaign.flight import fly, fly_batch, outcome, simulate
    from rotorloss.campaign.pool import _world_lanes
    from rotorloss.campaign.outputs import write_outputs
    from rotorloss.campaign.plan import Plan
    from rotorloss.campaign.runner import _progress_loop, open_campaign
    from rotorloss.campaign.pool import run_local

    load0 = os.getloadavg()[0]
    per_rotor = max(1, args.n // 4)
    plan = Plan(scenarios=["failure"], rotors=[1, 2, 3, 4], n=per_rotor, seed=7, duration=args.duration,
                dispersions=dsp.load(args.preset))
    if args.profile_flight is not None:
        if not 0 <= args.profile_flight < plan.n_flights:
            ap.error(f"--profile-flight takes 0..{plan.n_flights - 1}")
        m = fly(plan.spec(args.profile_flight))["metrics"]
        print(f"flight {args.profile_flight}: {m['duration_flown_s']:g} s flown")
        return
    # the profile-guided flight library the campaigns fly (built here when the cache has none)
    from rotorloss import native
    from rotorloss.campaign.training import prepare
    all_specs = [plan.spec(k) for k in range(plan.n_flights)]
    entry = native.profiled_flight_library_path()
    cached = entry is not None and native.profiled_ready(entry)
    t0 = time.perf_counter()
    profiled = prepare(all_specs)
    t_profile = time.perf_counter() - t0
    plain = native.build_flight_library(native.generated_dir(), native.find_compiler(), "double", profiled=False)
    # a flight that flies the whole minute (lost-control flights end early and are cheaper)
    spec = next(plan.spec(k) for k in range(plan.n_flights)
                if fly(plan.spec(k))["metrics"]["duration_flown_s"] >= args.duration - 1e-9)
    lanes = _world_lanes()
    full = _median_time(lambda: outcome(spec, simulate(spec, log=True)))
    fast = _median_time(lambda: fly(spec))
    side = _median_time(lambda: fly_batch([spec] * lanes)) / lanes

    def campaign(tmp, name, lanes, library=None):
        """One campaign -> (wall s, workers' CPU s, planning s, its store's flights);
        ``library``: the flight library its workers load (default: the cache's)."""
        out = Path(tmp) / name
        c0 = os.times()
        t0 = time.perf_counter()
        store, p = open_campaign(plan, out)
        specs = [p.spec(k) for k in range(p.n_flights)]
        t_plan = time.perf_counter() - t0
        if library:
            os.environ[native.FLIGHT_LIBRARY_ENV] = str(library)   # (the workers inherit it)
        try:
            _progress_loop(store, run_local(specs, args.workers, lanes=lanes), p.n_flights, 0, progress=False)
        finally:
            os.environ.pop(native.FLIGHT_LIBRARY_ENV, None)
        t_fly = time.perf_counter() - t0
        c1 = os.times()   # the workers have been joined: their CPU time is in children_*
        cpu = (c1.children_user + c1.children_system) - (c0.children_user + c0.children_system)
        flights = store.flights()
        store.close()
        return t_fly, cpu, t_plan, flights

    runs = {"lanes": [], "single": []} if profiled is None else {"lanes": [], "single": [], "plain": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(max(1, args.repeats)):
            runs["lanes"].append(campaign(tmp, f"lanes{r}", None))
            runs["single"].append(campaign(tmp, f"single{r}", 1))
            if profiled is not None:
                runs["plain"].append(campaign(tmp, f"plain{r}", None, plain))
        t_fly, cpu_workers, t_plan, flights = runs["lanes"][-1]
        same = all(_rows(run[3]) == _rows(flights) for kind in runs.values() for run in kind)
        t1 = time.perf_counter()
        summary = write_outputs(Path(tmp) / f"lanes{len(runs['lanes']) - 1}", plan, flights, figures=True)
        t_out = time.perf_counter() - t1
        (Path(tmp) / "noop").mkdir()
        t_noop = _machinery([plan.spec(k) for k in range(plan.n_flights)], args.workers, Path(tmp) / "noop")
    flown = sum(f["spec"] and f["result"].get("metrics", {}).get("duration_flown_s", 0) for f in flights)
    rate = {j: e["rate"] for j, e in summary["success"]["failure"].items()}

    print(f"{args.duration:g} s failure flights, preset {args.preset}; load average before: "
          f"{load0:.2f}, after: {os.getloadavg()[0]:.2f} (2-core machine shared with other jobs)")
    print(f"{'path':<44}{'time':>12}{'flights/s':>12}")
    print(f"{'one flight, full log (this process)':<44}{1e3 * full:>10.2f}ms{1 / full:>12.1f}")
    print(f"{'one flight, metrics only (this process)':<44}{1e3 * fast:>10.2f}ms{1 / fast:>12.1f}")
    print(f"{f'{lanes} flights in lanes, per flight (this process)':<44}{1e3 * side:>10.2f}ms{1 / side:>12.1f}"
          f"   ratio to one flight {side / fast:.2f}")
    build = "profile-guided build" if profiled is not None else "plain build"
    if profiled is not None:
        print(f"flight library: the profile-guided build ({'in the cache' if cached else f'built in {t_profile:.1f} s'})"
              f"; the plain one for the last rows")
    else:
        print("flight library: the plain build (no profile-guided build on this machine)")
    for kind, label in (("lanes", f"in lanes of {lanes}, {build}"), ("single", f"one flight at a time, {build}"),
                        ("plain", f"in lanes of {lanes}, plain build")):
        for t, cpu, _, _ in runs.get(kind, []):
            print(f"{f'campaign {plan.n_flights} flights, {args.workers} workers, {label}':<80}{t:>8.2f}s"
                  f"{plan.n_flights / t:>10.1f}/s   workers' CPU {1e3 * cpu / max(flown, 1e-9):.3f} ms per "
                  f"flown second ({cpu / t:.2f} cores busy)")
    med = {k: statistics.median(r[0] for r in v) for k, v in runs.items()}
    print(f"  median wall, lanes / one at a time: {med['lanes']:.2f} / {med['single']:.2f} s, ratio "
          f"{med['lanes'] / med['single']:.2f}; every campaign's stored rows the same: {same}")
    if "plain" in med:
        cpu = {k: statistics.median(r[1] for r in v) for k, v in runs.items()}
        print(f"  median wall, profile-guided / plain build (both in lanes): {med['lanes']:.2f} / "
              f"{med['plain']:.2f} s, ratio {med['lanes'] / med['plain']:.2f}; workers' CPU ratio "
              f"{cpu['lanes'] / cpu['plain']:.2f}")
    print(f"{f'machinery only (no-op flights), {args.workers} workers':<44}{t_noop:>11.2f}s"
          f"{plan.n_flights / t_noop:>12.1f}")
    print(f"  of which planning {t_plan:.2f} s; then outputs (CSV, summary, figures) {t_out:.2f} s")
    print(f"  flown: {flown / plan.n_flights:.1f} s of flight per flight on average "
          f"(lost-control flights end early); success by rotor {rate}")


if __name__ == "__main__":
    main()
