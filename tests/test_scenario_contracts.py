"""The scenarios and the simulator's options as the README describes them, in short flights.

Expected values are the README's ("Scenarios of simulate", "Common options")
and docs/guarantees.md's (world keys), or set by the test itself (its own
waypoints, its own spin reference), never read back from scenarios.py.
"""
import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss import scenarios as sc
from rotorloss.simulator import ConfigError, SimulationResult, Simulator


@pytest.fixture(scope="module")
def case():
    return FailureCase(2)


@pytest.fixture(scope="module")
def sim(case):
    return sc.outer_simulator(case)


def refs(r):
    return np.c_[r["x_ref"], r["y_ref"], r["z_ref"]]


def test_inner_scenario_flies_zero_tilt_and_the_hover_spin(case):
    """inner (Sec. IV.A): phi_d = theta_d = 0, r_d = r_bar, from Table 3's attitude and rates."""
    r, _ = sc.run_inner(case, duration=1.0)
    assert np.all(r["phi_ref"] == 0.0) and np.all(r["theta_ref"] == 0.0)
    assert np.all(r["r_ref"] == case.r_bar)
    np.testing.assert_array_equal(r.log[0, 1:7], [0.075, 0.025, 0.1, 0.03, 0.02, 2.7])


def test_an_explicit_spin_reference_is_flown(case):
    """refs = (phi_d, theta_d, r_d): the inner loop holds the spin it is given."""
    sim = Simulator(case)
    x0 = np.zeros(12)
    x0[5], x0[8] = case.r_bar, 50.0
    r_d = 1.05 * case.r_bar
    r = sim.run(20.0, x0=x0, refs=(0.0, 0.0, r_d), check_ground=False)
    assert np.all(r["r_ref"] == r_d)
    assert r["r"][-1] == pytest.approx(r_d, rel=1e-3)


def test_outer_scenario_flies_to_the_documented_hover(case, sim):
    """outer (Sec. IV.B): from Table 3 (position (5, 5, 5) m) to a hover at (0, 0, 1) m."""
    r, _ = sc.run_outer(case, duration=0.5, sim=sim)
    np.testing.assert_array_equal(refs(r)[-1], (0.0, 0.0, 1.0))
    np.testing.assert_array_equal(r.log[0, 7:10], (5.0, 5.0, 5.0))


def test_failure_scenario_starts_and_ends_at_the_documented_hover(case, sim):
    """failure: hover at (0, 0, 2) m, rotor J stops at 2 s, fly back to (0, 0, 2) m."""
    r = sc.run_scenario("failure", case, sim, duration=2.5)
    assert isinstance(r, SimulationResult)
    np.testing.assert_array_equal(r.log[0, 7:10], (0.0, 0.0, 2.0))
    np.testing.assert_array_equal(refs(r)[-1], (0.0, 0.0, 2.0))
    f2 = r["f2"]
    assert np.all(f2[r.t >= 2.0] == 0.0) and np.all(f2[r.t < 2.0] > 0.5)


@pytest.mark.parametrize("scenario", sc.SCENARIOS)
def test_every_scenario_dispatch_returns_the_flight(case, sim, scenario):
    r = sc.run_scenario(scenario, case, None if scenario == "inner" else sim, duration=0.2)
    assert isinstance(r, SimulationResult) and r.t[-1] == pytest.approx(0.2)


def test_waypoints_move_the_target_at_their_times(case, sim):
    steps = ((0.3, (1.0, -2.0, 3.0)), (0.6, (-4.0, 5.0, 6.0)))
    r, _ = sc.run_healthy(case, duration=1.0, sim=sim, steps=steps)
    t, ref = r.t, refs(r)
    np.testing.assert_array_equal(ref[t < 0.3 - 1e-9], np.tile((0.0, 0.0, 2.0), ((t < 0.3 - 1e-9).sum(), 1)))
    mid = (t >= 0.3 - 1e-9) & (t < 0.6 - 1e-9)
    np.testing.assert_array_equal(ref[mid], np.tile((1.0, -2.0, 3.0), (mid.sum(), 1)))
    late = t >= 0.6 - 1e-9
    np.testing.assert_array_equal(ref[late], np.tile((-4.0, 5.0, 6.0), (late.sum(), 1)))
    assert np.all(r["mode"] == 0)


def test_a_scalar_gyro_bias_is_drawn_per_axis_within_its_bound(case):
    """gyro_bias b (scalar): a per-flight constant per axis, uniform in [-b, b]."""
    biases = []
    for seed in range(6):
        sim = Simulator(case, world={"gyro_bias": 0.01, "seed": seed})
        x0 = np.zeros(12)
        x0[5], x0[8] = case.r_bar, 50.0
        r = sim.run(0.05, x0=x0, check_ground=False, measurements=True)
        bias = r.measurements[:, 3:6] - r.log[:, 4:7]
        np.testing.assert_allclose(bias, np.broadcast_to(bias[0], bias.shape), atol=1e-15)
        biases.append(bias[0])
    biases = np.array(biases)
    assert np.all(np.abs(biases) <= 0.01)
    assert biases.min() < 0 < biases.max()
    assert np.all(np.ptp(biases, axis=1) > 0)        # not one value for the three axes
    # a campaign's flights.csv gives each flight's bias per axis: the one its world applied
    from rotorloss.campaign.outputs import GYRO_COLUMNS, _drawn
    for seed, applied in enumerate(biases):
        row = _drawn({"drawn": {}, "world": {"gyro_bias": 0.01, "seed": seed}})
        np.testing.assert_allclose([row[c] for c in GYRO_COLUMNS], applied, atol=1e-15)


# docs/guarantees.md, --world FILE: (low, high) per key
WORLD_RANGES = {"tau_motor": (0.0, 1.0), "noise_attitude": (0.0, 1.0), "noise_rate": (0.0, 10.0),
                "noise_position": (0.0, 10.0), "noise_velocity": (0.0, 10.0), "gyro_bias": (0.0, 1.0),
                "latency_samples": (0, 64)}


@pytest.mark.parametrize("key", sorted(WORLD_RANGES))
def test_world_keys_at_their_documented_ends(key):
    lo, hi = WORLD_RANGES[key]
    for ok in (lo, hi):
        assert Simulator._check_world({key: ok})[key] == ok
    step = 1 if isinstance(hi, int) else hi * 1e-6
    for bad in (lo - step, hi + step):
        with pytest.raises(ConfigError):
            Simulator._check_world({key: bad})


def test_a_world_seed_is_taken_exactly_or_refused():
    """An integer seed is the seed written, beyond 2**53 too (it used to pass
    through a float: 2**53 + 1 flew as 2**53); a float one only where every
    integer is a float; fractions and negatives refused."""
    big = 2 ** 53 + 1
    assert Simulator._check_world({"seed": big})["seed"] == big
    assert Simulator._check_world({"seed": 2 ** 63 - 1})["seed"] == 2 ** 63 - 1
    assert Simulator._check_world({"seed": 12.0})["seed"] == 12
    for bad, message in ((2.0 ** 53, "a float beyond 2\\*\\*53"), (1.5, "whole number"), (-1, "outside"),
                         (2 ** 63, "outside"), (True, "must be a number")):
        with pytest.raises(ConfigError, match=message):
            Simulator._check_world({"seed": bad})


def test_flight_statuses(case):
    """A flight that tilts past the limit ends lost_control; one that hits the ground, crashed."""
    full = Simulator(case, inner="full")
    x0 = np.zeros(12)
    x0[5], x0[8] = case.r_bar, 50.0
    lost = full.run(2.0, x0=x0, refs=(0.3, 0.0, None), check_ground=False)
    assert lost.status == "lost_control" and lost.t[-1] < 2.0
    fall = np.zeros(12)
    fall[8], fall[11] = 0.5, -5.0
    crash, _ = sc.run_outer(case, duration=2.0, x0=fall, sim=sc.outer_simulator(case))
    assert crash.status == "crashed" and crash.t[-1] < 2.0


def test_sensor_noise_is_zero_mean_with_the_documented_deviation(case):
    """noise_* are standard deviations per sample (README, Common options): over
    4,001 samples per axis the measured minus true value has mean within 4 sigma/sqrt(n)
    of 0 and a standard deviation within 5 % of sigma, and the axes are uncorrelated."""
    sigma = {"noise_attitude": 1e-3, "noise_rate": 4e-3, "noise_position": 2e-3, "noise_velocity": 3e-3}
    sim = Simulator(case, world={**sigma, "seed": 9})
    x0 = np.zeros(12)
    x0[5], x0[8] = case.r_bar, 50.0
    r = sim.run(4.0, x0=x0, check_ground=False, measurements=True)
    err = r.measurements - r.log[:, 1:13]
    n = err.shape[0]
    for k, key in enumerate(("noise_attitude", "noise_rate", "noise_position", "noise_velocity")):
        e = err[:, 3 * k:3 * k + 3]
        s = sigma[key]
        assert np.all(np.abs(e.mean(axis=0)) < 4 * s / np.sqrt(n)), (key, e.mean(axis=0))
        np.testing.assert_allclose(e.std(axis=0), s, rtol=0.05)
        c = np.corrcoef(e.T)
        assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 0.1)


def test_scenarios_use_the_simulator_they_are_given_or_build_one(case):
    """With sim=None each scenario builds its own simulator; a given one is flown
    (here: its true vehicle is named in the result)."""
    from rotorloss.vehicle import Vehicle
    mine = sc.outer_simulator(case, true_vehicle=Vehicle.paper(m=0.51, name="mine"))
    for run in (sc.run_outer, sc.run_failure, sc.run_healthy):
        assert run(case, duration=0.1)[0].settings["true_vehicle"] == "paper"
        assert run(case, duration=0.1, sim=mine)[0].settings["true_vehicle"] == "mine"
    inner = Simulator(case, true_vehicle=Vehicle.paper(m=0.51, name="mine"))
    assert sc.run_inner(case, duration=0.1)[0].settings["true_vehicle"] == "paper"
    assert sc.run_inner(case, duration=0.1, sim=inner)[0].settings["true_vehicle"] == "mine"


def test_default_flights_last_60_s(case, sim):
    """README: inner (Sec. IV.A) 60 s; healthy, a 60 s flight with position steps;
    outer and failure, --duration's default 60 s."""
    for run, s in ((sc.run_outer, sim), (sc.run_failure, sim), (sc.run_healthy, sim), (sc.run_inner, None)):
        r = run(case, sim=s)[0] if s is not None else run(case)[0]
        assert r.t[-1] == pytest.approx(60.0), run.__name__


def test_layout_sizes_answer_minus_one_for_an_unknown_struct():
    """world.h: rl_layout_sizeof(0..4) the shared structs' sizes, -1 otherwise."""
    import ctypes
    from rotorloss.native import flight_library
    fl = flight_library("double")
    fn = fl.lib.rl_layout_sizeof
    fn.restype, fn.argtypes = ctypes.c_long, [ctypes.c_int]
    assert [fn(k) > 0 for k in range(5)] == [True] * 5
    assert fn(5) == -1 and fn(-1) == -1


def test_a_ramp_moves_every_component_of_the_set_point(case, sim):
    """outer["ramp"] = (start, rate, until): the set point is start + rate t until
    `until`, then the target (all three components)."""
    start, rate, until = (0.0, 0.0, 2.0), (0.5, -0.25, 0.2), 1.0
    r = sim.run(1.5, x0=sc.failure_initial_state(), failure={"t_fail": None},
                outer={"target": (0.5, -0.25, 2.2), "ramp": (start, rate, until)})
    t, ref = r.t, refs(r)
    during = t < until - 1e-9
    np.testing.assert_allclose(ref[during], np.array(start) + np.outer(t[during], rate), atol=1e-12)
    np.testing.assert_array_equal(ref[t >= until + 1e-9], np.tile((0.5, -0.25, 2.2), ((t >= until + 1e-9).sum(), 1)))


@pytest.mark.parametrize("k", range(10))
def test_the_world_refuses_a_non_finite_parameter(case, k):
    """config_ok: every one of the 10 plant parameters must be finite."""
    s = sc.outer_simulator(case)
    call = s._call

    def poisoned(W, *args):
        W.params[k] = float("nan")
        return call(W, *args)

    s._call = poisoned
    with pytest.raises(ConfigError, match="rejected the configuration"):
        s.run(0.1, outer={"target": (0, 0, 2)}, x0=sc.failure_initial_state())
