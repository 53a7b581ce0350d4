"""The fault-tolerant inner loop scheduled on the hover spin, and the descent
far above the target (docs/robustness.md, "Scheduling on the hover spin").

* Each rotor flies one of six Ks designs (hover-spin ratio rho = 0.85, 1,
  1.15, 1.3, 1.45, 1.6), picked from the outer loop's trim, which settles at (rho - 1) g.
  The thresholds are the bounds between neighbouring designs (the
  midpoints, the lightest design's at 0.88) widened by the hysteresis
  (arithmetic here); a switch maps Ks's state into the new
  design's modal coordinates so that both describe the same state of the
  dense (python-control) realization: checked by flying the dense and the
  flown realizations side by side, each from its own state.
* Far above the target the fault-tolerant loop descends faster than the
  1 m/s limit, at up to sqrt(2 a e), a = 0.3 m/s^2.
"""
import dataclasses

import numpy as np
import pytest

from rotorloss import scenarios as sc
from rotorloss.controller import OnboardController
from rotorloss.design import build_design, discretized_inner_loop
from rotorloss.failure_case import FailureCase
from rotorloss.outer_design import OuterLoopDesign
from rotorloss.vehicle import Vehicle
from struct_blocks import struct_block as _block

SCHEDULE = (0.85, 1.0, 1.15, 1.3, 1.45, 1.6)
# the blades' moment designed at these multiples of the model's, one per design
# (docs/robustness.md: the lightest at 1.5, the others at 1.3)
GYRO_SCALES = (1.5, 1.3, 1.3, 1.3, 1.3, 1.3)
HYSTERESIS = 0.02


def _dense_ks(rotor, rho):
    """Ks of the design at rho, in python-control's realization, W2 folded in."""
    v = Vehicle.paper(kr=0.006 / rho)
    g = GYRO_SCALES[SCHEDULE.index(rho)]
    _c, _d, ctl = discretized_inner_loop(v, rotor, "parked", None, 1000.0, (("gyro_scale", g), ("gyroscopic", True)))
    A, B, C, D = (np.atleast_2d(M) for M in ctl.Ks)
    W2 = ctl.W2[3]
    return A, B @ W2, C, D @ W2


def _fly(A, B, C, D, x, inputs):
    ys = []
    for z in inputs:
        ys.append(C @ x + D @ z)
        x = A @ x + B @ z
    return x, np.array(ys)


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_the_state_map_carries_the_same_state_into_the_neighbouring_design(rotor):
    d = build_design()
    I = d.struct.inner[rotor - 1]
    n, ny, nw = I.nks, I.ny, I.nw
    rng = np.random.default_rng(rotor)
    z = rng.normal(size=(80, ny))
    for a in range(len(SCHEDULE) - 1):
        for src, dst, m in ((a, a + 1, 2 * a), (a + 1, a, 2 * a + 1)):
            # the same input through the dense design and the flown (modal) one
            x_dense, y_dense = _fly(*_dense_ks(rotor, SCHEDULE[src]), np.zeros(n), z)
            K = _block(I, "ks", src, n, ny, nw)
            x_flown, y_flown = _fly(K[:n, :n], K[:n, n:], K[n:, :n], K[n:, n:], np.zeros(n), z)
            assert np.allclose(y_flown, y_dense, rtol=0, atol=1e-9 * np.abs(y_dense).max())
            # map the flown state; the destination, flown from it, must answer as
            # the dense destination does from the dense state
            M = _block(I, "map", m, n, 0, 0)
            Kb = _block(I, "ks", dst, n, ny, nw)
            z2 = rng.normal(size=(40, ny))
            _, y_b = _fly(Kb[:n, :n], Kb[:n, n:], Kb[n:, :n], Kb[n:, n:], M @ x_flown, z2)
            _, y_ref = _fly(*_dense_ks(rotor, SCHEDULE[dst]), x_dense, z2)
            assert np.allclose(y_b, y_ref, rtol=0, atol=1e-9 * np.abs(y_ref).max()), (src, dst)


def test_thresholds_are_the_bounds_widened_by_the_hysteresis():
    """The lightest design's bound at 0.88 (docs/robustness.md, "The lightest
    design's reach"), the others at the midpoints between their designs."""
    D = build_design().struct
    assert D.nsched == 6 and D.sched_home == 1
    mid = [(a + b) / 2 for a, b in zip(SCHEDULE, SCHEDULE[1:])]   # 0.925, 1.075, 1.225, 1.375, 1.525
    bounds = [0.88] + mid[1:]
    assert list(D.sched_up[:5]) == pytest.approx([m + HYSTERESIS for m in bounds], abs=1e-15)
    assert list(D.sched_down[1:6]) == pytest.approx([m - HYSTERESIS for m in bounds], abs=1e-15)


def test_without_bounds_the_thresholds_are_the_midpoints():
    D = build_design(outer=OuterLoopDesign(schedule_bounds=None)).struct
    mid = [(a + b) / 2 for a, b in zip(SCHEDULE, SCHEDULE[1:])]
    assert list(D.sched_up[:5]) == pytest.approx([m + HYSTERESIS for m in mid], abs=1e-15)
    assert list(D.sched_down[1:6]) == pytest.approx([m - HYSTERESIS for m in mid], abs=1e-15)


@pytest.mark.parametrize("bounds", [
    (0.88, 1.075, 1.225, 1.375),            # one short
    (0.86, 1.075, 1.225, 1.375, 1.525, 1.7),
    (0.88, 1.16, 1.225, 1.375, 1.525),      # past its upper design (1.15)
    (0.88, 1.14, 1.225, 1.375, 1.525),      # within the hysteresis of its upper design
    (0.84, 1.075, 1.225, 1.375, 1.525),     # below its lower design (0.85)
    (0.86, 1.075, 1.225, 1.375, 1.525),     # within the hysteresis of its lower design
    (float("nan"), 1.075, 1.225, 1.375, 1.525),
    (True, 1.075, 1.225, 1.375, 1.525),
    0.88,
])
def test_bad_schedule_bounds_are_refused(bounds):
    """A one-line ValueError naming the option, nothing else (an IndexError
    from a count nobody checked is a failure too)."""
    try:
        build_design(outer=OuterLoopDesign(schedule_bounds=bounds))
    except Exception as e:    # noqa: BLE001 - the kind of error is what is tested
        assert isinstance(e, ValueError) and "schedule_bounds" in str(e) and "\n" not in str(e), repr(e)
    else:
        raise AssertionError(f"schedule_bounds={bounds!r} was accepted")


def _hover():
    m = np.zeros(12)
    m[8] = 2.0
    return m


def test_the_trim_moves_the_schedule_with_hysteresis():
    """The outer loop's trim ki_z * oi[2] = (rho - 1) g picks the design, on a
    sample between outer-loop samples; a rho inside the hysteresis band moves
    nothing."""
    d = build_design()
    ki_z, g = d.struct.ki_z, d.vehicle.g
    ctl = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    ctl.report_failure(2)
    assert ctl.state.sched == 1
    every = d.struct.outer_every

    def settle_at(rho):
        # an outer sample first (it integrates the trim), then set the trim and
        # take one sample between outer samples
        while ctl.state.samples_ft % every != 0:
            ctl.step(_hover())
        ctl.step(_hover())
        ctl.state.oi[2] = (rho - 1.0) * g / ki_z
        ctl.step(_hover())
        return ctl.state.sched

    assert settle_at(0.87) == 1          # inside the band (down at 0.88 - 0.02)
    assert settle_at(0.855) == 0
    assert settle_at(0.89) == 0          # back up only past 0.88 + 0.02
    assert settle_at(0.91) == 1
    assert settle_at(1.09) == 1          # up at 1.095
    assert settle_at(1.10) == 2
    assert settle_at(1.06) == 2          # down at 1.055
    assert settle_at(1.05) == 1


@pytest.mark.parametrize("rho, expected", [(0.8, 0), (1.0, 1), (1.2, 2)])
def test_a_flight_ends_on_the_design_of_its_hover_spin(rho, expected):
    """The true vehicle hovers at rho r_bar (k_r / rho): after the outer flight
    the controller flies the design nearest rho, having moved at least once
    and at most three times, or not at all for rho = 1 (measured: 1, 0 and
    1; 3 at 1.2 with 3258cb6's spin hold, which kept Table 3's spin while the
    1.3 rad/s trim settled: up, back and up again)."""
    case = FailureCase(1)
    sim = sc.outer_simulator(case, true_vehicle=Vehicle.paper(kr=0.006 / rho, name="true"))
    r, _ = sc.run_outer(case, sim=sim, log=False)
    assert r.status == "ok" and r.summary["max_error_last"] < 0.05
    assert r.summary["sched_end"] == expected
    moves = r.summary["sched_switches"]
    assert moves == 0 if expected == 1 else 1 <= moves <= 3


def test_one_design_without_scheduling_never_switches():
    case = FailureCase(1)
    sim = sc.outer_simulator(case, true_vehicle=Vehicle.paper(kr=0.006 / 0.8, name="true"),
                             outer_design=OuterLoopDesign.fixed())
    assert sim.onboard.struct.nsched == 1
    r, _ = sc.run_outer(case, sim=sim, log=False)
    assert r.summary["sched_end"] == 0 and r.summary["sched_switches"] == 0


@pytest.mark.parametrize("schedule, hysteresis, match", [
    ((1.0, 0.9), 0.02, "ascend"),
    ((0.0, 1.0), 0.02, "positive"),
    ((0.15, 1.0), 0.02, "trim band"),
    ((0.9, 1.0), 0.05, "hysteresis"),
    ((0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2), 0.02, "RL_NSCHED_MAX"),
])
def test_bad_schedules_are_refused(schedule, hysteresis, match):
    with pytest.raises(ValueError, match=match):
        build_design(outer=OuterLoopDesign(schedule=schedule, schedule_hysteresis=hysteresis, gyro_scale=1.3,
                                           schedule_bounds=None))


def _descent(outer):
    case = FailureCase(1)
    sim = sc.outer_simulator(case, outer_design=outer)
    x0 = sc.inner_initial_state(case)
    x0[5] = case.r_bar
    x0[6:9] = (0.0, 0.0, 40.0)
    return sim.run(60.0, x0=x0, outer={"target": (0.0, 0.0, 2.0)})


def test_far_above_the_target_the_descent_follows_the_braking_profile():
    """From 40 m: faster than 1 m/s while far above (measured 4.65 m/s at
    most), never more than 0.15 m/s beyond sqrt(2 a (z - 2)) with a =
    0.3 m/s^2 (measured 0.080), below 3 m within 20 s (14.1 s; 37.0 s at the
    1 m/s limit, which the start overshoots to 1.28 m/s), at most 0.2 m
    below the target (0.12 m) and on it at the end."""
    r = _descent(OuterLoopDesign())
    z, vz, t = r["z"], r["vz"], r.t
    assert r.status == "ok"
    assert -vz[z > 10.0].min() > 3.0
    profile = np.maximum(1.0, np.sqrt(2 * 0.3 * np.maximum(z - 2.0, 0.0)))
    assert (-vz - profile).max() < 0.15
    assert t[np.argmax(z < 3.0)] < 20.0
    assert z.min() > 1.8 and abs(z[-1] - 2.0) < 0.01
    # without the profile the descent stays near the 1 m/s limit (1.28 m/s at the
    # start; the same test tells the two apart)
    r0 = _descent(dataclasses.replace(OuterLoopDesign(), descent_accel=0.0))
    assert -r0["vz"][r0["z"] > 10.0].min() < 1.35 and r0.t[np.argmax(r0["z"] < 3.0)] > 30.0


def _tol10_detector_plan(controller):
    from rotorloss.campaign import dispersions as dsp
    from rotorloss.campaign.plan import Plan
    disp = dsp.load("tolerance10")
    disp["detector"] = dsp.Dispersion("scenario", "detector", "constant", (1,))
    return Plan(scenarios=["failure"], rotors=[1, 2, 3, 4], n=1000, seed=7, duration=60.0,
                dispersions=disp, controller=controller)


@pytest.mark.parametrize("flight, fixed_status", [(78, "ok"), (97, "crashed")])
def test_scheduling_recovers_flights_the_fixed_design_loses(flight, fixed_status):
    """Two flights of the tolerance10 detector campaign (seed 7; rotor 1),
    flown by the fixed design and by the scheduled one.  Flight 78: a light
    vehicle for its spin (rho = 0.825), thrown up to ~55 m by the spin-up:
    the fixed design ends 7.8 m off (still descending at 1 m/s), the
    scheduled one within 0.011 m.  Flight 97: heavy for its spin (rho =
    1.234): the fixed design crashes, the scheduled one ends within 0.0064 m."""
    from rotorloss.campaign import flight as fl
    fixed = fl.fly(_tol10_detector_plan("fixed").spec(flight))
    robust = fl.fly(_tol10_detector_plan("robust").spec(flight))
    assert fixed["status"] == fixed_status and not fixed["success"]
    assert robust["status"] == "ok" and robust["success"]
    assert robust["metrics"]["final_position_error_m"] < 0.05


def _meas(k):
    """A spinning, tilting, drifting measurement sequence (the loops' states move)."""
    m = np.zeros(12)
    m[0], m[1] = 0.02 * np.sin(0.3 * k), -0.015 * np.cos(0.2 * k)
    m[3], m[4], m[5] = 0.1 * np.cos(0.25 * k), 0.08 * np.sin(0.35 * k), 1.9 + 0.05 * np.sin(0.1 * k)
    m[6:9] = 0.01 * k, -0.005 * k, 2.0 + 0.002 * k
    return m


@pytest.mark.parametrize("rotor", [1, 2])
@pytest.mark.parametrize("to, m", [(0, 1), (2, 2)])   # down (map 1: 1 -> 0), up (map 2: 1 -> 2)
def test_a_move_flies_on_as_the_single_design_it_moved_to(rotor, to, m):
    """A controller that moves from design 1 to design ``to`` must, from the
    moving sample on, command exactly what a controller designed on that
    design's vehicle alone (k_r / rho, one design, its own law constants)
    commands from the same state, its Ks state mapped by the struct's map
    (checked against the dense designs above).  A wrong or missing state
    map, or the law flown with the constants or r_bar of the design left,
    gives other commands."""
    import ctypes
    d = build_design()
    rho = SCHEDULE[to]
    single = build_design(Vehicle.paper(kr=0.006 / rho),
                          outer=OuterLoopDesign(schedule=(1.0,), gyro_scale=GYRO_SCALES[to]))
    single.struct.md_over_kr = d.struct.md_over_kr   # the outer loop's model of the spin: the paper's
    a = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    a.report_failure(rotor)
    every = d.struct.outer_every
    k = 0
    while k < 25 or a.state.samples_ft % every != every - 1:
        a.step(_meas(k))
        k += 1
    assert a.state.sched == 1
    a.state.oi[2] = (rho + (0.01 if to else -0.01) - 1.0) * d.vehicle.g / d.struct.ki_z
    law = {1: 1, 2: 1}[rotor]                     # rotor 2 flies rotor 1's loops, reflected
    assert a.state.law_rotor == law
    I = d.struct.inner[law - 1]
    n = I.nks
    M = _block(I, "map", m, n, 0, 0)

    def single_from(state, mapped):
        """A controller on the single design, in ``state`` (Ks's state mapped or not)."""
        c = OnboardController(single, position=(0, 0, 2), yaw=0.0)
        ctypes.memmove(ctypes.addressof(c.state), ctypes.addressof(state), ctypes.sizeof(state))
        c.state.design = ctypes.addressof(single.struct)
        c.state.sched = 0
        if mapped:
            c.state.ks_x[:n] = list(M @ np.array(state.ks_x[:n]))
        return c

    b, unmapped = single_from(a.state, True), single_from(a.state, False)
    _, f_unmapped = unmapped.step(_meas(k))
    for j in range(20):
        _, fa = a.step(_meas(k + j))
        _, fb = b.step(_meas(k + j))
        assert a.state.sched == to
        assert np.allclose(fa, fb, rtol=1e-12, atol=1e-12), (j, fa, fb)
        if j == 0:   # without the map the same start flies differently (the test can tell)
            assert not np.allclose(f_unmapped, fa, rtol=1e-9, atol=1e-9)


def test_the_schedule_moves_when_every_sample_is_an_outer_one():
    """Below 150 Hz the outer loop runs every sample (outer_every = 1): the
    schedule must still move, on those samples."""
    d = build_design(rate_hz=100.0)
    assert d.struct.outer_every == 1
    ctl = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    ctl.report_failure(1)
    ctl.step(_hover())
    ctl.state.oi[2] = (1.2 - 1.0) * d.vehicle.g / d.struct.ki_z
    ctl.step(_hover())
    assert ctl.state.sched == 2


@pytest.mark.parametrize("field, value", [("nsched", 0), ("nsched", 7), ("sched_home", 6),
                                          ("sched_home", -1), ("sched_up", 0.0)])
def test_init_refuses_a_design_with_a_bad_schedule(field, value):
    """rl_init_design returns RL_ERR_ARG for a schedule it cannot fly: no
    design, more than RL_NSCHED_MAX, a home outside it, thresholds out of
    order (sched_up[0] = 0 below sched_down[1])."""
    from rotorloss.controller import ControllerError
    d = build_design()
    if field == "sched_up":
        d.struct.sched_up[0] = value
    else:
        setattr(d.struct, field, value)
    with pytest.raises(ControllerError):
        OnboardController(d, position=(0, 0, 2), yaw=0.0)


def test_a_flight_that_never_goes_fault_tolerant_reports_no_design():
    case = FailureCase(1)
    r, _ = sc.run_healthy(case, duration=2.0, log=False)
    assert r.summary["declared_rotor"] == 0
    assert r.summary["sched_end"] == -1 and r.summary["sched_switches"] == 0


def test_capacities_are_the_entries_the_schedule_uses():
    """A tight bundle compiles RL_KS_NNZ_MAX, RL_MAP_NNZ_MAX and RL_NSCHED_MAX
    from Design.capacities: they must equal the non-zero entries of the six
    Ks blocks and the ten state maps, counted here block by block."""
    d = build_design()
    caps = d.capacities
    ks, maps = [], []
    for I in d.struct.inner:
        n, ny, nw = I.nks, I.ny, I.nw
        ks.append(sum(np.count_nonzero(_block(I, "ks", k, n, ny, nw)) for k in range(6)))
        maps.append(sum(np.count_nonzero(_block(I, "map", m, n, 0, 0)) for m in range(10)))
    assert caps["RL_NSCHED_MAX"] == 6
    assert caps["RL_KS_NNZ_MAX"] == max(ks) and caps["RL_MAP_NNZ_MAX"] == max(maps)
    one = build_design(outer=OuterLoopDesign.fixed()).capacities
    assert one["RL_NSCHED_MAX"] == 1 and one["RL_MAP_NNZ_MAX"] == 1   # no maps: the smallest array


def test_a_design_beyond_the_ks_pool_is_refused_naming_the_capacity():
    """docs/embedded.md, "Capacities": a K_s pool over RL_KS_NNZ_MAX (255 in the
    simulator's library) is refused in one line that names the capacity, and
    one that fills it exactly is taken whole."""
    from rotorloss.design import _put_rows, sparse_block
    from rotorloss.native import flight_library
    I = flight_library("double").structs["rl_inner_design"]()
    cap = len(I.ks)
    assert cap == 255
    dense = lambda n: sparse_block(np.ones((n, n)), np.ones((n, 1)), np.ones((1, n)), np.ones((1, 1)), 1, 1)
    blocks = [dense(14)] + [dense(1)] * 7 + [dense(0)] * 2   # 15 x 15 + 7 x 4 + 2 x 1 = 255: just fits
    assert sum(len(b[2]) for b in blocks) == 255
    _put_rows(I, "ks", blocks)
    assert list(I.ks_row[:len(blocks[0][0])]) == blocks[0][0] and I.ks[254].val == 1.0
    with pytest.raises(ValueError, match=r"^ks has 256 non-zero entries, more than the controller's capacity "
                                         r"\(RL_KS_NNZ_MAX = 255\)$"):
        _put_rows(I, "ks", [dense(15)])        # 16 x 16: one entry too many
