"""The world's lanes fly what single flights fly, bit for bit.

* derive/lanes.py translates only the statement forms it knows, and refuses
  any other line of generated code;
* the lanes' RK4 step (csrc/world_plant.c, generated/plant_lanes.h) equals
  the scalar step rl_world_plant_rk4_u lane by lane, to the bit, at random
  states and at the trig's and fmax's edges (angles beyond 2^19 rad, NaN and
  infinities, thrusts below zero and -0), in the vector build and in the
  plain one;
* rl_world_run_lanes's summaries equal rl_world_run's byte for byte for
  campaign flights of every scenario the lanes fly, for flights that end
  early, at the start or on a refused configuration, and for lanes that
  cannot fly together (they fly one after the other);
* ``flight.fly_batch`` gives ``flight.fly``'s rows, and one flight's error
  leaves the others flying;
* the pool flies batches, and a flight that raises, hangs or kills its
  worker inside a batch is the one recorded: the others are flown alone.
"""
import ctypes
import math
import os
import signal
import time

import numpy as np
import pytest

from derive.lanes import LaneError, to_lanes
from rotorloss.campaign import dispersions as dsp
from rotorloss.campaign.flight import fly, fly_batch, simulate
from rotorloss.campaign.plan import Plan
from rotorloss.campaign.pool import run_local
from rotorloss.native import FlightLibrary, flight_library
from rotorloss.simulator import ConfigError, fly_lanes

from test_world_speed import H, PARAMS


# -- the translation ----------------------------------------------------------------

_FUNCTION = """static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {
  casadi_real a0, a1, a2;
  a0=arg[0]? arg[0][3] : 0;
  a1=2.;
  a2=(a1*a0);
  a2=(2.*a2);
  a2=(-a2);
  a1=sqrt(a0);
  a1=casadi_fmax(a1,a2);
  if (res[0]!=0) res[0][0]=a1;
  return 0;
}
"""


def test_lanes_translate_the_known_forms():
    assert to_lanes(_FUNCTION) == [
        "  rl_lanes a0, a1, a2;", "  a0=arg[0][3];", "  a1=RL_LANES_SPLAT(2.);", "  a2=(a1*a0);",
        "  a2=(2.*a2);", "  a2=(-a2);", "  a1=rl_lanes_sqrt(a0);", "  a1=rl_lanes_fmax(a1,a2);",
        "  if (res[0]!=0) res[0][0]=a1;"]


@pytest.mark.parametrize("line", [
    "a1=tan(a0);",                      # a call with no lane version
    "a1=casadi_sq(a0);",
    "if (a0>a1) a2=a0;",                # control flow
    "for (i=0; i<3; ++i) a1=(a1+a0);",
    "a1=(a0<a2);",                      # a comparison's 0/1 is no lane value
    "a1=arg[0][3];",                    # an argument not as CasADi writes it
    "w[0]=a1;",                         # the work vector
    "a1=(a0*a2*a0);",
])
def test_lanes_refuse_any_other_line(line):
    text = _FUNCTION.replace("  a2=(-a2);\n", f"  {line}\n")
    with pytest.raises(LaneError, match="no lane translation"):
        to_lanes(text)


def test_lanes_need_the_function():
    with pytest.raises(LaneError, match="no function"):
        to_lanes(_FUNCTION, "casadi_f1")


# -- the step -----------------------------------------------------------------------

@pytest.fixture(scope="module", params=["auto", "plain"])
def library(request):
    """The flight library as the campaigns build it, and without the vector flags."""
    return flight_library("double") if request.param == "auto" else FlightLibrary("double", vector=False)


def _rk4_u(lib, params, x, f0, fm, fe):
    fn = lib.rl_world_plant_rk4_u
    fn.restype, fn.argtypes = None, [ctypes.c_void_p] * 5 + [ctypes.c_double]
    x = np.array(x, dtype=float)
    arrs = [np.ascontiguousarray(a, dtype=float) for a in (params, f0, fm, fe)]
    fn(arrs[0].ctypes.data, x.ctypes.data, arrs[1].ctypes.data, arrs[2].ctypes.data, arrs[3].ctypes.data, H)
    return x


def _rk4_lanes(library, params, xs, f0s, fms, fes):
    """rl_world_plant_rk4_soa on the lanes' layout (value j of lane l at
    [j, l]); the lanes beyond the flights given fly copies of the first."""
    fn = library.lib.rl_world_plant_rk4_soa
    fn.restype, fn.argtypes = None, [ctypes.c_void_p] * 5 + [ctypes.c_double]
    lanes = library.lanes
    pick = lambda group: np.ascontiguousarray(
        np.array([group[l if l < len(group) else 0] for l in range(lanes)], dtype=float).T)
    P, X, FA, FM, FE = (pick(g) for g in (params, xs, f0s, fms, fes))
    fn(P.ctypes.data, X.ctypes.data, FA.ctypes.data, FM.ctypes.data, FE.ctypes.data, H)
    return [X[:, l].copy() for l in range(len(xs))]


def _state(rng, k):
    x = np.empty(12)
    x[0:2] = rng.uniform(-1.2, 1.2, 2)
    x[2] = rng.uniform(-40.0, 40.0)
    x[3:6] = rng.uniform(-30.0, 30.0, 3)
    x[6:12] = rng.uniform(-50.0, 50.0, 6)
    edge = k % 9
    if edge == 1:
        x[2] = rng.choice([1.0, -1.0]) * rng.uniform(2.0 ** 19, 2.0 ** 30)   # libm's own trig
    elif edge == 2:
        x[0] = math.nan
    elif edge == 3:
        x[1] = -math.inf
    elif edge == 4:
        x[2] = 2.0 ** 19                                                  # the limit itself
    elif edge == 5:
        x[2] = math.pi / 4 * rng.integers(-8, 9)                          # quadrant edges
    f = rng.uniform(-0.5, 6.0, 4)
    if edge == 6:
        f[rng.integers(4)] = -0.0
    elif edge == 7:
        f[rng.integers(4)] = math.nan
    return x, f, PARAMS * rng.uniform(0.8, 1.2, 10)


def _same_bits(a, b):
    return np.array_equal(np.asarray(a).view(np.int64), np.asarray(b).view(np.int64))


def test_the_lanes_step_is_the_scalar_step_bit_for_bit(library):
    lanes = library.lanes
    rng = np.random.default_rng(20261224)
    for trial in range(300):
        n = 1 + trial % lanes
        draws = [_state(rng, trial * lanes + i) for i in range(n)]
        fms = [f + rng.uniform(-0.3, 0.3, 4) for _, f, _ in draws]
        fes = [f + rng.uniform(-0.6, 0.6, 4) for _, f, _ in draws]
        got = _rk4_lanes(library, [p for _, _, p in draws], [x for x, _, _ in draws],
                         [f for _, f, _ in draws], fms, fes)
        for i, (x, f, p) in enumerate(draws):
            ref = _rk4_u(library.lib, p, x, f, fms[i], fes[i])
            assert _same_bits(got[i], ref), (trial, i, got[i] - ref)


def test_the_vector_build_is_where_the_machine_has_it():
    from rotorloss.native import find_compiler, vector_build_supported
    assert flight_library("double").vector == vector_build_supported(find_compiler())
    assert FlightLibrary("double", vector=False).vector is False


# -- whole flights ------------------------------------------------------------------

def _specs(preset, scenarios, n, seed):
    plan = Plan(scenarios=scenarios, rotors=[1, 2, 3, 4], n=n, seed=seed, duration=6.0,
                dispersions=dsp.load(preset))
    return [plan.spec(k) for k in range(plan.n_flights)]


def test_lanes_fly_every_flight_as_it_flies_alone():
    """tolerance20, the onboard detector, healthy flights (the detector's
    false alarms), outer flights, and flights lost or crashed early (a
    vehicle 1.45 times as heavy as drawn, a start spinning over);
    groups of 1..RL_LANES.  Each summary byte for byte rl_world_run's."""
    specs = (_specs("tolerance20", ["failure", "outer"], 3, 11)
             + _specs("tolerance10", ["healthy"], 1, 5))
    for s in specs[::3]:
        s["scenario_values"]["detector"] = True
    for s in specs[1::7]:
        s["true_vehicle"] = dict(s["true_vehicle"], m=1.45 * s["true_vehicle"]["m"])
    pending = [simulate(s, log=False, defer=True) for s in specs]
    pending[5].x0[3] = 40.0   # a roll rate that tips it over within a few samples
    lib = pending[0].sim._flight
    alone = [bytes(_world_run(lib, p.W, p.design, p.x0, p.f0)[1]) for p in pending]
    start = 0
    for size in (1, 2, 3, 4, 4, 4, 4, 4, 4, 4):
        fly_lanes(pending[start:start + size])
        start += size
    assert start >= len(specs)
    assert [bytes(p.summ) for p in pending] == alone
    statuses = [p.summ.status for p in pending]
    assert 0 in statuses and set(statuses) & {1, 2}, statuses
    assert min(p.summ.rows for p in pending) < 100, "a flight should end within the first samples"
    assert len({p.summ.rows for p in pending}) > 2


def _lanes_call(lib, Ws, D, x0s, f0s, stop):
    """rl_world_run_lanes's arguments (stop: a ctypes int) and the summaries it fills."""
    S = [lib.structs["rl_world_summary"]() for _ in Ws]
    ptrs = lambda values: (ctypes.c_void_p * len(Ws))(*values)
    args = (len(Ws), ptrs(ctypes.addressof(W) for W in Ws), ptrs(ctypes.addressof(d) for d in D),
            ptrs(x.ctypes.data for x in x0s), ptrs(f.ctypes.data for f in f0s),
            ctypes.addressof(stop), ptrs(ctypes.addressof(s) for s in S))
    return args, S


def _world_run_lanes(lib, Ws, D, x0s, f0s, stop=0):
    stop_flag = ctypes.c_int(stop)
    args, S = _lanes_call(lib, Ws, D, x0s, f0s, stop_flag)
    return lib.lib.rl_world_run_lanes(*args), S


def _world_run(lib, W, d, x0, f0):
    S = lib.structs["rl_world_summary"]()
    rows = lib.lib.rl_world_run(ctypes.addressof(W), ctypes.addressof(d), x0.ctypes.data, f0.ctypes.data,
                                None, None, None, ctypes.addressof(S))
    return rows, S


def _pending(n, seed=3):
    specs = _specs("tolerance10", ["failure"], 1, seed)[:n]
    return [simulate(s, log=False, defer=True) for s in specs]


@pytest.mark.parametrize("change", ["bad_config", "lost_at_start", "other_step", "other_dt",
                                    "staircase", "shorter", "latency"])
def test_lanes_with_odd_flights_among_them(change):
    """A refused configuration, a start beyond the tilt limit, a flight of
    another step (or number of steps per sample) or motor model (the lanes
    then take turns), one shorter than the others, one with more latency:
    every summary as alone."""
    ps = _pending(4)
    lib = ps[0].sim._flight
    W = ps[1].W
    if change == "bad_config":
        W.tau_motor = -1.0
    elif change == "lost_at_start":
        ps[1].x0[0] = 1.5
    elif change == "other_step":
        W.dt, W.steps_per_sample = W.dt / 2, 2 * W.steps_per_sample
    elif change == "other_dt":   # the same steps per sample, of another length
        W.dt = 0.75 * W.dt
    elif change == "staircase":
        W.staircase_motors = 1
    elif change == "shorter":
        W.n_samples = 1234
    elif change == "latency":
        W.latency_samples = 7
    alone = [_world_run(lib, p.W, p.design, p.x0, p.f0)[1] for p in ps]
    rc, got = _world_run_lanes(lib, [p.W for p in ps], [p.design for p in ps],
                               [p.x0 for p in ps], [p.f0 for p in ps])
    assert rc == 0
    assert [bytes(s) for s in got] == [bytes(s) for s in alone]
    expected = {"bad_config": 3, "lost_at_start": 1}.get(change)
    if expected is not None:
        assert got[1].status == expected and got[1].rows == 0
        assert all(s.status == 0 for i, s in enumerate(got) if i != 1)


def test_lanes_refuse_what_they_cannot_fly():
    ps = _pending(1)
    lib = ps[0].sim._flight
    lanes = lib.lanes
    args = ([ps[0].W] * (lanes + 1), [ps[0].design] * (lanes + 1),
            [ps[0].x0] * (lanes + 1), [ps[0].f0] * (lanes + 1))
    assert _world_run_lanes(lib, *args)[0] == 1                  # more than RL_LANES
    fn = lib.lib.rl_world_run_lanes
    assert fn(0, None, None, None, None, None, None) == 1         # none
    assert fn(1, None, None, None, None, None, None) == 1         # NULL arrays


def test_lanes_stop_when_asked():
    ps = _pending(3)
    lib = ps[0].sim._flight
    rc, got = _world_run_lanes(lib, [p.W for p in ps], [p.design for p in ps],
                               [p.x0 for p in ps], [p.f0 for p in ps], stop=1)
    assert rc == 0 and [(s.status, s.rows) for s in got] == [(4, 0)] * 3


def test_lanes_stop_in_flight():
    """The stop flag set while the lanes fly: each flight ends interrupted
    within a sample, its summary what it had flown."""
    import threading
    ps = _pending(4)
    lib = ps[0].sim._flight
    stop = ctypes.c_int(0)
    args, S = _lanes_call(lib, [p.W for p in ps], [p.design for p in ps], [p.x0 for p in ps],
                          [p.f0 for p in ps], stop)
    th = threading.Thread(target=lambda: lib.lib.rl_world_run_lanes(*args))
    th.start()
    while S[0].t_end == 0.0 and th.is_alive():   # the lanes have begun (t_end moves every sample)
        time.sleep(0.001)
    stop.value = 1
    th.join()
    full = ps[0].W.n_samples + 1
    assert all(s.status == 4 for s in S), [s.status for s in S]
    assert all(0 < s.rows < full for s in S), [s.rows for s in S]


def test_deferred_flights_of_one_simulator_keep_their_own_settings():
    """Two flights deferred on one simulator, the detector on for the first
    and off (a reported failure) for the second: each flies as it does alone."""
    from rotorloss import FailureCase
    from rotorloss import scenarios as sc
    sim = sc.outer_simulator(FailureCase(2))
    kw = dict(x0=sc.failure_initial_state(), outer={"target": (0.0, 0.0, 2.0)}, log=False)
    runs = [{"t_fail": 1.0, "detect_delay": None}, {"t_fail": 1.0, "detect_delay": 0.1}]
    alone = [sim.run(3.0, failure=f, **kw).summary for f in runs]
    pending = [sim.run(3.0, failure=f, defer=True, **kw) for f in runs]
    fly_lanes(pending)
    got = [p.finish().summary for p in pending]
    assert [g["declared_at"] for g in got] == [a["declared_at"] for a in alone]
    assert got == alone


def test_a_deferred_flight_not_flown_is_refused():
    spec = _specs("tolerance10", ["failure"], 1, 3)[0]
    with pytest.raises(ConfigError, match="not been flown"):
        simulate(spec, log=False, defer=True).finish()


def test_a_deferred_flight_is_metrics_only():
    spec = _specs("tolerance10", ["failure"], 1, 3)[0]
    with pytest.raises(ConfigError, match="metrics only"):
        simulate(spec, log=True, defer=True)


def _without_time(row):
    return {k: v for k, v in row.items() if k != "elapsed_s"}


def test_fly_batch_gives_fly_s_rows_and_keeps_errors_apart():
    specs = _specs("tolerance20", ["failure", "outer"], 1, 7)[:5] + _specs("ideal", ["inner"], 1, 1)[:1]
    broken = dict(specs[2], scenario_values={**specs[2]["scenario_values"], "t_fail": "soon"})
    given = specs[:2] + [broken] + specs[2:]
    batch = fly_batch(given)
    assert [f for f, _, _ in batch] == [s["flight"] for s in given]
    assert [k for _, k, _ in batch] == ["ok", "ok", "error", "ok", "ok", "ok", "ok"]
    rows = [_without_time(r) for _, k, r in batch if k == "ok"]
    assert rows == [_without_time(fly(s)) for s in specs]
    assert all(r["elapsed_s"] > 0 for _, k, r in batch if k == "ok")


# -- the pool -----------------------------------------------------------------------

def faulty_batch(specs):
    """The batch stand-in (imported by the worker processes): each spec's
    ``faulty`` in turn, in one call, as fly_batch flies several; a batch
    with a "short" flight returns one result too few, one with a "reversed"
    flight its results in the reverse order."""
    from tests.test_campaign import faulty
    if any(s["mode"] == "batch_raises" for s in specs):
        raise RuntimeError("the batch function's own failure")
    out = []
    for s in specs:
        try:
            out.append((s["flight"], "ok", faulty(dict(s, mode="ok") if s["mode"] in ("short", "reversed")
                                                  else s)))
        except Exception as e:
            out.append((s["flight"], "error", e))
    if any(s["mode"] == "short" for s in specs):
        return out[:-1]
    return out[::-1] if any(s["mode"] == "reversed" for s in specs) else out


def test_pool_refuses_results_that_do_not_match_the_batch():
    """A batch function that returns one result too few, or its results out of
    order: every flight of that batch is an error, none gets another's row;
    one that raises: its flights are flown one by one; the other batches fly."""
    specs = [{"flight": i, "mode": m} for i, m in enumerate(["ok", "short", "ok", "ok", "ok", "ok",
                                                                "reversed", "ok", "ok",
                                                                "batch_raises", "ok", "ok"])]
    got = {spec["flight"]: (row, err) for spec, row, err, _ in
           run_local(specs, workers=1, time_limit=30.0, fn="tests.test_campaign:faulty",
                     batch_fn="tests.test_world_lanes:faulty_batch", lanes=3)}
    assert sorted(got) == list(range(12))
    for i in (0, 1, 2, 6, 7, 8):
        assert got[i][0] is None and "the batch's results name the flights" in got[i][1], got[i]
    for i in (3, 4, 5, 9, 10, 11):   # (a batch function that raises: its flights flown one by one)
        assert got[i][0]["metrics"]["x"] == i


def test_a_batch_s_results_are_matched_by_count_and_flight():
    """The pool's own check of what a worker (or a Dask task) sent back: a
    list of another length, or naming other flights, is each flight's error."""
    from rotorloss.campaign.pool import _batch_results
    batch = [{"flight": 4}, {"flight": 5}, {"flight": 6}]
    rows = [("ok", {"x": 4}), ("ok", {"x": 5}), ("ok", {"x": 6})]
    good = list(_batch_results(batch, rows, [4, 5, 6], 3.0))
    assert [(s["flight"], row, err) for s, row, err, _ in good] == [
        (4, {"x": 4}, None), (5, {"x": 5}, None), (6, {"x": 6}, None)]
    assert [t for *_, t in good] == [1.0, 1.0, 1.0]
    for results, flights in ((rows[:2], [4, 5]), (rows, [4, 6, 5]), (rows + rows[:1], [4, 5, 6, 4])):
        bad = list(_batch_results(batch, results, flights, 3.0))
        assert [s["flight"] for s, *_ in bad] == [4, 5, 6]
        assert all(row is None and "results for 3 flights" in err for _, row, err, _ in bad), bad


def _faulty_outcomes(modes, run, errors=()):
    """{flight: (row, error)} of the stand-in flights of ``modes`` flown by
    ``run`` in batches of three; every "ok" flight its own row (but those of
    ``errors``), every other one an error and no row."""
    specs = [{"flight": i, "mode": m} for i, m in enumerate(modes)]
    got = {spec["flight"]: (row, err) for spec, row, err, _ in
           run(specs, fn="tests.test_campaign:faulty", batch_fn="tests.test_world_lanes:faulty_batch", lanes=3)}
    assert sorted(got) == list(range(len(modes)))
    for i, m in enumerate(modes):
        row, err = got[i]
        if m == "ok" and i not in errors:
            assert row["metrics"]["x"] == i and err is None, (i, err)
        else:
            assert row is None and err, (i, row)
    return got


def test_pool_in_batches_records_the_flight_that_broke_it():
    """Batches of three (the first flown whole, each result to its own
    flight), with a flight slower than the time limit (1.5 s against 1 s),
    timed out in its batch as it is alone: the limit is a flight's."""
    modes = ["ok", "ok", "ok", "ok", "slow", "ok", "raise", "ok", "hang", "ok", "ok", "crash", "ok", "ok"]
    got = _faulty_outcomes(modes, lambda specs, **kw: run_local(specs, workers=2, time_limit=1.0, **kw))
    assert "timed out after 1 s" in got[4][1]
    assert "ZeroDivisionError: bad draw" in got[6][1]
    assert "timed out after 1 s" in got[8][1]
    assert "worker process died (signal 9)" in got[11][1]


def test_the_vector_build_flies_the_plain_build_s_flights():
    """The vector flags (-mavx2, no FMA, no contraction) change no bit of a
    flight: the same summaries, byte for byte, from a library built without them."""
    from rotorloss.native import find_compiler, vector_build_supported
    if not vector_build_supported(find_compiler()):
        pytest.skip("no AVX2 here: both builds are the plain one")
    plain = FlightLibrary("double", vector=False)
    specs = _specs("tolerance20", ["failure", "outer"], 1, 13)
    specs[0]["scenario_values"]["detector"] = True
    for p in [simulate(s, log=False, defer=True) for s in specs]:
        auto = p.sim._flight
        assert auto.vector
        ref = bytes(_world_run(plain, p.W, p.design, p.x0, p.f0)[1])
        assert bytes(_world_run(auto, p.W, p.design, p.x0, p.f0)[1]) == ref
        rc, got = _world_run_lanes(auto, [p.W], [p.design], [p.x0], [p.f0])
        assert rc == 0 and bytes(got[0]) == ref


class _Cluster:
    """A Dask client as cluster_lanes and the campaign's view of the cluster
    see it: its workers' threads and each worker's answer, or an error."""

    def __init__(self, answers, threads=None):
        self.answers = answers
        self.threads = threads
        self.asked = []

    def wait_for_workers(self, n, timeout=None):
        self.waited = n

    def nthreads(self):
        if isinstance(self.answers, Exception):
            raise self.answers
        return dict(self.threads) if self.threads is not None else {w: 1 for w in self.answers}

    def processing(self):
        return {w: () for w in self.nthreads()}

    def run(self, fn, workers=None):
        assert getattr(self, "waited", 0) >= 1 or self.threads is not None, "asked before any worker had joined"
        if isinstance(self.answers, Exception):
            raise self.answers
        self.asked.append(sorted(workers) if workers is not None else None)
        return {w: v for w, v in self.answers.items() if workers is None or w in workers}


def test_a_dask_campaigns_lanes_are_its_workers_not_the_clients(monkeypatch):
    """The batches' size on a cluster is the fewest lanes any worker flies
    (a worker without the vector build would fly a batch one flight after
    the other against one flight's time limit), whatever this process's own
    build; this process's only when no worker answers."""
    from rotorloss.campaign import pool
    monkeypatch.setattr(pool, "default_lanes", lambda: 4)
    assert pool.cluster_lanes(_Cluster({"tcp://a": 4, "tcp://b": 1, "tcp://c": 4})) == 1
    assert pool.cluster_lanes(_Cluster({"tcp://a": 4, "tcp://b": 4})) == 4
    monkeypatch.setattr(pool, "default_lanes", lambda: 1)
    assert pool.cluster_lanes(_Cluster({"tcp://a": 4, "tcp://b": 4})) == 4
    assert pool.cluster_lanes(_Cluster({"tcp://a": 2, "tcp://b": "4", "tcp://c": True})) == 2
    assert pool.cluster_lanes(_Cluster({})) == 1
    assert pool.cluster_lanes(_Cluster(OSError("no workers"))) == 1
    monkeypatch.setattr(pool, "default_lanes", lambda: 4)
    assert pool.cluster_lanes(_Cluster(OSError("no workers"))) == 4


def test_a_dask_campaign_sees_the_workers_that_join():
    """The campaign looks at the cluster again (at most once a second): a
    worker that joins is asked its lanes once, its threads widen the tasks
    in flight, one with fewer lanes shrinks the batches, and one that
    leaves no longer counts; lanes the caller fixed stay fixed."""
    from rotorloss.campaign.pool import _ClusterView
    c = _Cluster({"tcp://a": 4}, threads={"tcp://a": 2})
    v = _ClusterView(c, lanes_fixed=False, every=1.0)
    assert v.first_lanes() == 4 and v.window() == 2 and c.asked == [["tcp://a"]]
    c.answers = {"tcp://a": 4, "tcp://b": 1}
    c.threads = {"tcp://a": 2, "tcp://b": 3}
    v.look(v.looked + 0.5)                   # within the second: not looked at again
    assert v.window() == 2 and v.lanes(4) == 4
    v.look(v.looked + 1.0)
    assert v.window() == 5 and v.lanes(4) == 1 and c.asked[-1] == ["tcp://b"]
    c.threads = {"tcp://a": 2}               # b left: a's lanes again
    v.look(v.looked + 1.0)
    assert v.window() == 2 and v.lanes(1) == 4 and len(c.asked) == 2
    c.threads = {"tcp://a": 2, "tcp://c": 1}  # c's answer unusable: the batches as they were
    c.answers = {"tcp://a": 4, "tcp://c": "4"}
    v.look(v.looked + 1.0)
    assert v.window() == 3 and v.lanes(4) == 4
    c.answers = OSError("scheduler gone")    # the last look stands
    v.look(v.looked + 1.0)
    assert v.window() == 3 and v.lanes(4) == 4
    fixed = _ClusterView(_Cluster({"tcp://a": 4, "tcp://b": 1}, threads={"tcp://a": 1, "tcp://b": 1}),
                         lanes_fixed=True)
    fixed.look(None)
    assert fixed.window() == 2 and fixed.lanes(3) == 3 and fixed.client.asked == []


def _worker_window(spec):
    """A stand-in flight that takes 0.3 s (``hang``: ``spec["hang"]`` s) and says when it ran."""
    import time as _time
    t0 = _time.time()
    _time.sleep(spec.get("hang", 0.3))
    return {"status": "ok", "success": True, "metrics": {"x": spec["flight"], "t0": t0, "t1": _time.time()}}


def test_a_dask_campaign_shares_its_work_with_a_worker_that_joins():
    """A real LocalCluster that starts with one single-threaded worker and
    gets a second once the campaign is under way: from then on two flights
    are in flight at a time (before, the tasks in flight stayed the
    threads counted at the start, so the second worker never flew beside
    the first)."""
    pytest.importorskip("dask")
    from dask.distributed import LocalCluster
    from rotorloss.campaign.pool import run_dask
    specs = [{"flight": i} for i in range(24)]
    spans = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        for spec, row, err, _ in run_dask(specs, cl.scheduler_address, time_limit=60.0,
                                          fn="tests.test_world_lanes:_worker_window", lanes=1):
            assert err is None, err
            spans.append((row["metrics"]["t0"], row["metrics"]["t1"]))
            if len(spans) == 1:
                cl.scale(2)
    assert len(spans) == 24
    spans.sort()
    overlaps = sum(1 for (a0, a1), (b0, _) in zip(spans, spans[1:]) if b0 < a1 - 0.05)
    assert overlaps >= 3, spans


def test_a_dask_flight_past_its_time_limit_holds_only_its_own_thread():
    """Dask cannot stop a task cancelled past its time limit: it runs on in
    its worker's thread, and a task sent there waits behind it.  So that
    worker is sent nothing until the task has left it: only the slow
    flight is timed out (before, flights sent to its worker after it were
    recorded as timed out too, which flights depended on the scheduling),
    and once it ends the worker flies again beside the other."""
    pytest.importorskip("dask")
    from dask.distributed import LocalCluster
    from rotorloss.campaign.pool import run_dask
    specs = [{"flight": 0, "hang": 4.0}] + [{"flight": i} for i in range(1, 31)]
    got, spans = {}, []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        t_start = time.time()
        for spec, row, err, _ in run_dask(specs, cl.scheduler_address, time_limit=1.5,
                                          fn="tests.test_world_lanes:_worker_window", lanes=1):
            got[spec["flight"]] = err
            if row:
                spans.append((row["metrics"]["t0"], row["metrics"]["t1"]))
    assert sorted(got) == list(range(31))
    assert "timed out after 1.5 s" in got[0]
    assert [f for f, err in got.items() if err and f != 0] == []
    # after the slow flight's end (4 s) and a look (1 s), two flights fly at a time again
    late = sorted(sp for sp in spans if sp[0] > t_start + 4.0)
    overlaps = sum(1 for (a0, a1), (b0, _) in zip(late, late[1:]) if b0 < a1 - 0.05)
    assert overlaps >= 2, (t_start, late)


def test_a_dask_campaign_whose_every_worker_hangs_restarts_them():
    """A flight that never ends on a one-worker cluster holds the only
    worker: after another time limit the campaign restarts it (Dask's
    nanny), and the other flights are flown, none of them timed out."""
    pytest.importorskip("dask")
    from dask.distributed import LocalCluster
    from rotorloss.campaign.pool import run_dask
    specs = [{"flight": 0, "hang": 60.0}] + [{"flight": i} for i in range(1, 5)]   # (60 s: "never")
    got = {}
    t0 = time.monotonic()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        for spec, row, err, _ in run_dask(specs, cl.scheduler_address, time_limit=1.0,
                                          fn="tests.test_world_lanes:_worker_window", lanes=1):
            got[spec["flight"]] = err
    assert sorted(got) == list(range(5))
    assert "timed out after 1 s" in got[0]
    assert [f for f, err in got.items() if err and f != 0] == []
    assert time.monotonic() - t0 < 40   # (the restart, not the flight's end)


def test_a_dask_campaign_that_loses_its_scheduler_says_so_and_records_no_error(capfd):
    """The scheduler gone mid-campaign: one CampaignError naming it (the
    CLI's one-line exit 2), no flight recorded as an error for it, and the
    Dask client's own error log kept off the terminal."""
    pytest.importorskip("dask")
    import logging
    from dask.distributed import LocalCluster
    from rotorloss.campaign.plan import CampaignError
    from rotorloss.campaign.pool import run_dask
    specs = [{"flight": i} for i in range(40)]
    rows = []
    level = logging.getLogger("distributed.client").level
    cl = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        # (the client waits connect_timeout for the scheduler to come back: 30 s by default)
        with pytest.raises(Exception) as raised:
            for spec, row, err, _ in run_dask(specs, cl.scheduler_address, time_limit=60.0,
                                              fn="tests.test_world_lanes:_worker_window", lanes=1,
                                              connect_timeout=3.0):
                rows.append((spec["flight"], err))
                if len(rows) == 2:
                    cl.close()
    finally:
        cl.close()
    assert isinstance(raised.value, CampaignError), raised.value
    assert "lost the Dask scheduler at tcp://" in str(raised.value)
    assert 2 <= len(rows) < 40 and all(err is None for _, err in rows), rows
    assert logging.getLogger("distributed.client").level == level
    assert "distributed.client - ERROR" not in capfd.readouterr().err


def test_the_dask_client_s_error_log_is_off_while_a_campaign_flies():
    """(A real scheduler killed under a campaign has the client log its
    reconnection's traceback at ERROR: docs/world.md.)"""
    import logging
    from rotorloss.campaign.pool import _client_log_quiet
    import distributed  # noqa: F401  (its loggers)
    for name in ("distributed.client", "distributed.batched", "distributed.core"):
        log = logging.getLogger(name)
        before = log.level
        with _client_log_quiet():
            assert not log.isEnabledFor(logging.ERROR), name
        assert log.level == before


def test_a_dask_worker_that_flies_other_code_is_refused(tmp_path):
    """A worker whose code is not the campaign's (here: its generated laws'
    directory holds one file more) is refused with one CampaignError before
    any of its rows is taken; a worker of the same code is not."""
    pytest.importorskip("dask")
    import shutil
    from dask.distributed import LocalCluster
    from rotorloss.campaign.plan import CampaignError
    from rotorloss.campaign.pool import run_dask
    from rotorloss.native import generated_dir
    other = tmp_path / "generated"
    shutil.copytree(generated_dir(), other)
    (other / "NOTE.txt").write_text("one file more\n")
    specs = [{"flight": i} for i in range(3)]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      env={"ROTORLOSS_GENERATED_DIR": str(other)}) as cl:
        rows = []
        with pytest.raises(CampaignError, match="flies other code than this campaign"):
            for item in run_dask(specs, cl.scheduler_address, time_limit=60.0,
                                 fn="tests.test_world_lanes:_worker_window", lanes=1):
                rows.append(item)
        assert rows == []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        assert len(list(run_dask(specs, cl.scheduler_address, time_limit=60.0,
                                 fn="tests.test_world_lanes:_worker_window", lanes=1))) == 3


def test_a_dask_campaign_without_workers_is_refused_and_waits_for_them_without_timing_out():
    """No worker within the wait: one CampaignError, no flight recorded.
    Every worker gone mid-campaign and back later: the flights wait (their
    time limits do not run without a worker; before, a flight sent to a
    cluster without workers was stored as timed out)."""
    pytest.importorskip("dask")
    import threading
    from dask.distributed import LocalCluster
    from rotorloss.campaign.plan import CampaignError
    from rotorloss.campaign.pool import run_dask
    specs = [{"flight": i} for i in range(12)]
    with LocalCluster(n_workers=0, processes=True, dashboard_address=None) as cl:
        with pytest.raises(CampaignError, match="no Dask worker joined the scheduler"):
            list(run_dask(specs, cl.scheduler_address, fn="tests.test_world_lanes:_worker_window", lanes=1,
                          connect_timeout=2.0))
    got = {}
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        gone = threading.Timer(1.0, lambda: cl.scale(0))
        back = threading.Timer(5.0, lambda: cl.scale(1))
        gone.start()
        back.start()
        try:
            for spec, row, err, _ in run_dask(specs, cl.scheduler_address, time_limit=2.0,
                                              fn="tests.test_world_lanes:_worker_window", lanes=1):
                got[spec["flight"]] = err
        finally:
            gone.cancel()
            back.cancel()
    assert sorted(got) == list(range(12)) and all(err is None for err in got.values()), got


def test_an_answer_without_a_code_digest_is_a_worker_of_other_code():
    """A worker of a build before the digest answers with its results alone:
    that is a worker of other code (one CampaignError), not each flight's
    error ("not enough values to unpack", stored for good)."""
    from rotorloss.campaign.plan import CampaignError
    from rotorloss.campaign.pool import _from_worker, code_digest
    ours = code_digest()
    good = (ours, "tcp://w", [("ok", 0, {})])
    assert _from_worker(good, ours) == good
    for old in ([("ok", 0, {})], ("0" * 64, "tcp://w", []), (None, None, None)):
        with pytest.raises(Exception) as raised:
            _from_worker(old, ours)
        assert isinstance(raised.value, CampaignError), raised.value
        assert "flies other code than this campaign" in str(raised.value)


def test_a_dask_flight_is_never_moved_behind_a_cancelled_one():
    """One worker held by a flight past its time limit, and the free one
    leaving: the flights sent to it are sent again, not moved onto the held
    worker behind the cancelled flight (where one was recorded as timed
    out); the held worker is restarted and flies them."""
    pytest.importorskip("dask")
    import threading
    from dask.distributed import Client, LocalCluster
    from rotorloss.campaign.pool import _executing, run_dask
    specs = [{"flight": 0, "hang": 25.0}] + [{"flight": i, "hang": 1.0} for i in range(1, 9)]
    got = {}
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            Client(cl.scheduler_address) as side:
        def retire_the_free_one():
            hung = [w for w, keys in side.run(_executing).items() if any("flights-0-" in k for k in keys)]
            side.retire_workers([w for w in side.nthreads() if w not in hung], close_workers=True, remove=True)
        timer = threading.Timer(4.5, retire_the_free_one)   # (flight 0 past its 3 s: its worker held)
        timer.start()
        try:
            for spec, row, err, _ in run_dask(specs, cl.scheduler_address, time_limit=3.0, connect_timeout=5.0,
                                              fn="tests.test_world_lanes:_worker_window", lanes=1):
                got[spec["flight"]] = err
        finally:
            timer.cancel()
    assert sorted(got) == list(range(9))
    assert "timed out" in got[0] and [f for f, err in got.items() if err and f != 0] == [], got


def test_a_dask_campaign_whose_workers_all_leave_ends_in_one_line():
    """Every worker gone and none back within the wait (a scheduler
    restarted under the campaign leaves it so): one CampaignError, not a
    campaign that waits forever."""
    pytest.importorskip("dask")
    from dask.distributed import LocalCluster
    from rotorloss.campaign.plan import CampaignError
    from rotorloss.campaign.pool import run_dask
    import threading
    specs = [{"flight": i} for i in range(30)]
    rows, raised = [], []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        def campaign():
            try:
                for spec, row, err, _ in run_dask(specs, cl.scheduler_address, time_limit=60.0,
                                                  connect_timeout=3.0, lanes=1,
                                                  fn="tests.test_world_lanes:_worker_window"):
                    rows.append(err)
                    if len(rows) == 2:
                        cl.scale(0)
            except Exception as e:
                raised.append(e)
        flying = threading.Thread(target=campaign, daemon=True)
        flying.start()
        flying.join(40)
        assert not flying.is_alive(), "the campaign still waits for a worker after 40 s"
    assert len(raised) == 1 and isinstance(raised[0], CampaignError), raised
    assert "has had no worker for 3 s" in str(raised[0])
    assert all(err is None for err in rows)


def test_dask_in_batches_records_the_flight_that_broke_it():
    """The Dask path's batches on a real LocalCluster with worker processes:
    a flight that raises is its own error; a batch whose flight kills its
    worker is flown again one flight per task, and only that flight is
    recorded as an error; a task's results that do not match its flights
    (a "short" batch) are each of its flights' error, so the Dask path
    batches (Dask told to give up on a task at the first death;
    one worker, so that no other task shares the dying worker's: Dask counts
    a death against every task on it)."""
    dask = pytest.importorskip("dask")
    from dask.distributed import LocalCluster
    from rotorloss.campaign.pool import run_dask
    modes = ["ok", "raise", "ok", "crash", "ok", "ok", "ok", "short", "ok"]
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
            got = _faulty_outcomes(modes, lambda specs, **kw: run_dask(specs, cl.scheduler_address,
                                                                       time_limit=60.0, **kw),
                                   errors={6, 8})
    assert "ZeroDivisionError: bad draw" in got[1][1]
    assert "KilledWorker" in got[3][1]
    # flights 6-8 were one task (batched): its short result is each of its flights' error
    assert all("the batch's results name the flights" in got[i][1] for i in (6, 7, 8)), got
