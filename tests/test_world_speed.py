"""The world's faster paths fly what the plain ones would.

* The RK4 step (csrc/world_plant.c evaluates its own inline copy of the
  generated plant, with its own sin and cos) equals the classical step written
  out here in the world's operation order on the generated plant's own compiled
  wrapper (generated/plant.c through the runtime library, libm's sin and cos)
  to the last few bits, and reads each stage's thrust at its own time.
* Its sin and cos are within 1 ulp of 50-digit references for |x| <= pi/4 and
  within 2^-52 absolute up to 2^19 rad (mpmath, independent of both libm and
  the code); near the zeros beyond pi/4 only absolutely (the reduction's
  pi/2 in two parts leaves ~1e-21 in r), within 2^-60 there.
* The sensor noise (csrc/world.c draws each sample's noise ahead, while the
  plant integrates) is the stream of its documented generator, splitmix64 +
  a 128-layer ziggurat, drawn in the sensors' order, re-implemented here: every
  measurement handed to the controller equals state + bias + sigma * draw.
"""
import ctypes
import math

import mpmath
import numpy as np
import pytest

from rotorloss.native import default_library, flight_library

H = 1e-3  # the world's RK4 step at 1 kHz (s)
PARAMS = np.array([0.5, 9.81, 0.0062, 0.0122, 0.28, 0.0023, 0.0055, 0.0065, 1.4e-5, 3.1e-5])


def _world_rk4(params, x, f, h, steps=1):
    fn = flight_library("double").lib.rl_world_rk4
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_long]
    params = np.ascontiguousarray(params, dtype=float)
    x = np.array(x, dtype=float)
    f = np.ascontiguousarray(f, dtype=float)
    assert fn(params.ctypes.data, x.ctypes.data, f.ctypes.data, h, steps) == 0
    return x


def _world_rk4_u(params, x, f0, f_mid, f_end, h):
    fn = flight_library("double").lib.rl_world_plant_rk4_u
    fn.restype = None
    fn.argtypes = [ctypes.c_void_p] * 5 + [ctypes.c_double]
    arrs = [np.ascontiguousarray(a, dtype=float) for a in (params, f0, f_mid, f_end)]
    x = np.array(x, dtype=float)
    fn(arrs[0].ctypes.data, x.ctypes.data, arrs[1].ctypes.data, arrs[2].ctypes.data,
       arrs[3].ctypes.data, h)
    return x


def _rk4_here(plant, params, x, f, h, f_mid=None, f_end=None):
    """Classical RK4 in the world's order of operations (IEEE double, no
    contraction); thrusts f at the start, f_mid at h/2, f_end at h."""
    f_mid = f if f_mid is None else f_mid
    f_end = f if f_end is None else f_end
    k1 = plant(x, f, params)
    k2 = plant(x + 0.5 * h * k1, f_mid, params)
    k3 = plant(x + 0.5 * h * k2, f_mid, params)
    k4 = plant(x + h * k3, f_end, params)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _random_point(rng, n):
    x = np.empty(12)
    x[0:2] = rng.uniform(-1.2, 1.2, 2)
    x[2] = rng.uniform(-40.0, 40.0) if n % 4 else rng.uniform(-1e4, 1e4)  # spun-up yaw
    x[3:6] = rng.uniform(-30.0, 30.0, 3)
    x[6:9] = rng.uniform(-50.0, 50.0, 3)
    x[9:12] = rng.uniform(-10.0, 10.0, 3)
    f = rng.uniform(-0.5, 6.0, 4)              # below zero too: the plant's max(0, f)
    if n % 5 == 0:
        f[rng.integers(4)] = 0.0               # a stopped rotor
    return x, f, PARAMS * rng.uniform(0.8, 1.2, 10)


def _bits(got, ref, x0):
    """|got - ref| in units of eps times the state and the step's change (the trig's last bits)."""
    return np.abs(got - ref) / (np.finfo(float).eps * (np.abs(ref) + np.abs(ref - x0)) + 1e-300)


def test_world_rk4_step_is_the_generated_plant_step_to_its_last_bits():
    """At random states, thrusts and vehicles: within 8 eps of the state plus
    the step's change, every component (measured: 2.1)."""
    plant = default_library().function("plant")
    rng = np.random.default_rng(20140202)
    for n in range(400):
        x, f, params = _random_point(rng, n)
        got, ref = _world_rk4(params, x, f, H), _rk4_here(plant, params, x, f, H)
        assert np.max(_bits(got, ref, x)) <= 8.0, (n, got - ref)


def test_world_rk4_many_steps_stay_with_the_steps_one_by_one():
    plant = default_library().function("plant")
    x = np.array([0.2, -0.3, 0.4, 1.0, -2.0, 25.0, 0.0, 0.0, 1.0, 0.5, -0.2, 0.1])
    f = np.array([1.4, 0.0, 1.3, 1.2])
    y = x.copy()
    for _ in range(200):
        y = _rk4_here(plant, PARAMS, y, f, H)
    np.testing.assert_allclose(_world_rk4(PARAMS, x, f, H, 200), y, rtol=1e-13, atol=1e-15)


def test_world_rk4_stages_read_the_thrust_of_their_own_time():
    """rl_world_plant_rk4_u: stage 1 at the start's thrusts, 2 and 3 at the
    middle's, 4 at the end's, as the step written here; with the thrusts
    swapped between stages the step moves by far more than its rounding."""
    plant = default_library().function("plant")
    rng = np.random.default_rng(7)
    for n in range(100):
        x, f0, params = _random_point(rng, n)
        f_mid, f_end = f0 + rng.uniform(-0.3, 0.3, 4), f0 + rng.uniform(-0.6, 0.6, 4)
        got = _world_rk4_u(params, x, f0, f_mid, f_end, H)
        ref = _rk4_here(plant, params, x, f0, H, f_mid, f_end)
        assert np.max(_bits(got, ref, x)) <= 8.0, (n, got - ref)
        wrong = _rk4_here(plant, params, x, f_end, H, f_mid, f0)
        assert np.max(np.abs(wrong - ref)) > 1e6 * np.max(np.abs(got - ref)) + 1e-12


def _world_sin_cos():
    fn = flight_library("double").lib.rl_world_sin_cos
    fn.restype = None
    fn.argtypes = [ctypes.c_double, ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double)]
    s, c = ctypes.c_double(), ctypes.c_double()

    def sin_cos(x):
        fn(x, ctypes.byref(s), ctypes.byref(c))
        return s.value, c.value
    return sin_cos


@pytest.mark.parametrize("lo, hi", [(0.0, math.pi / 4), (math.pi / 4, 40.0), (40.0, 2.0 ** 19)])
def test_world_sin_cos_against_50_digit_references(lo, hi):
    """Over random arguments and the quadrant edges: within 1 ulp on
    |x| <= pi/4 (measured 0.73), within 2 ulp and 2^-52 absolute beyond
    (measured 1.41 ulp, 1.0014 * 2^-53); libm itself is within 0.52 ulp.
    (Random arguments do not land near the zeros: the test below.)"""
    sin_cos = _world_sin_cos()
    rng = np.random.default_rng(int(hi))
    xs = list(rng.uniform(lo, hi, 1500) * rng.choice([-1.0, 1.0], 1500))
    if lo > 0:  # either side of the quadrant boundaries k pi/2 +- pi/4
        xs += [math.nextafter((k + 0.5) * math.pi / 2, d) for k in (1, 2, 3, 7) for d in (0, 10)]
    mpmath.mp.dps = 50
    ulps, absolute = 0.0, 0.0
    for x in xs:
        for got, exact in zip(sin_cos(x), (mpmath.sin(mpmath.mpf(x)), mpmath.cos(mpmath.mpf(x)))):
            err = abs(mpmath.mpf(got) - exact)
            ulps = max(ulps, float(err / math.ulp(abs(float(exact)))))
            absolute = max(absolute, float(err))
    if hi <= math.pi / 4:
        assert ulps <= 1.0, ulps
    else:
        assert ulps <= 2.0 and absolute <= 2.0 ** -52, (ulps, absolute)


def test_world_sin_cos_near_their_zeros_beyond_pi_over_4():
    """At and beside the doubles nearest k pi/2 (k up to 3e5), where the result
    is tiny: within 2^-60 absolute (measured 1.9e-20, 2^-65.5).  In ulp of such
    a result the error is large (cos of the double nearest pi/2 is 2.9e5 ulp
    off): the reduction keeps pi/2 to two parts, which the plant cannot see."""
    sin_cos = _world_sin_cos()
    mpmath.mp.dps = 60
    worst = 0.0
    for k in list(range(1, 120)) + [1000, 12345, 61422, 300000]:
        x0 = float(mpmath.mpf(k) * mpmath.pi / 2)
        for x in (math.nextafter(x0, -math.inf), x0, math.nextafter(x0, math.inf)):
            for got, exact in zip(sin_cos(x), (mpmath.sin(mpmath.mpf(x)), mpmath.cos(mpmath.mpf(x)))):
                worst = max(worst, float(abs(mpmath.mpf(got) - exact)))
    assert worst <= 2.0 ** -60, worst


def test_world_sin_cos_of_special_arguments():
    sin_cos = _world_sin_cos()
    assert sin_cos(0.0) == (0.0, 1.0) and sin_cos(-0.0) == (0.0, 1.0)  # (sin -0 is +0 here)
    for x in (2.0 ** 19, -3e7, 1e300):          # beyond the reduction: libm's values
        assert sin_cos(x) == (math.sin(x), math.cos(x))
    for x in (math.inf, -math.inf, math.nan):
        assert all(math.isnan(v) for v in sin_cos(x))


# -- sensor noise ------------------------------------------------------------------

_M64 = (1 << 64) - 1


_ZIG_R, _ZIG_V = 3.442619855899, 9.91256303526217e-3  # Marsaglia & Tsang (2000), 128 layers


def _ziggurat_layers():
    """The 128 layers of equal area v under exp(-x^2/2), from Marsaglia & Tsang's r and v."""
    f = lambda x: math.exp(-0.5 * x * x)
    xs = [_ZIG_V / f(_ZIG_R), _ZIG_R]
    for i in range(1, 127):
        xs.append(math.sqrt(-2.0 * math.log(_ZIG_V / xs[i] + f(xs[i]))))
    xs.append(0.0)
    return xs, [f(x) for x in xs[:128]] + [1.0]


class _Stream:
    """splitmix64 (Steele, Lea & Flood 2014) + the 128-layer ziggurat (Marsaglia & Tsang 2000).

    One 64-bit word: bits 0-6 the layer, bit 7 the sign, bits 11-63 the point
    across the layer; the wedges and the tail draw further (0, 1] uniforms.
    """

    def __init__(self, seed):
        self.s = seed & _M64
        self.x, self.f = _ziggurat_layers()

    def _next(self):
        self.s = (self.s + 0x9E3779B97F4A7C15) & _M64
        z = self.s
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
        return z ^ (z >> 31)

    def _uniform(self):  # (0, 1]
        return (float(self._next() >> 11) + 1.0) * (1.0 / 9007199254740992.0)

    def gauss(self):
        while True:
            u = self._next()
            i, sign = u & 127, (-1.0 if u & 128 else 1.0)
            z = float(u >> 11) * (1.0 / 9007199254740992.0) * self.x[i]
            if z < self.x[i + 1]:
                return sign * z
            if i == 0:
                while True:
                    a = -math.log(self._uniform()) / _ZIG_R
                    b = -math.log(self._uniform())
                    if not b + b < a * a:
                        return sign * (_ZIG_R + a)
            if self.f[i] + self._uniform() * (self.f[i + 1] - self.f[i]) < math.exp(-0.5 * z * z):
                return sign * z


def test_the_ziggurat_layers_have_equal_area_and_close_at_the_top():
    """Each layer's rectangle has area v; the base one with its tail too; the top closes."""
    xs, fs = _ziggurat_layers()
    assert all(a > b for a, b in zip(xs, xs[1:]))
    assert xs[0] * fs[1] == pytest.approx(_ZIG_V, rel=1e-14)  # the base strip, its width v / f(r)
    for i in range(1, 127):
        assert xs[i] * (fs[i + 1] - fs[i]) == pytest.approx(_ZIG_V, rel=1e-12)
    assert xs[127] * (1.0 - fs[127]) == pytest.approx(_ZIG_V, rel=1e-8)  # r, v to 13 digits
    # the base layer: r f(r) plus the tail's integral is v as well
    tail = math.sqrt(math.pi / 2.0) * math.erfc(_ZIG_R / math.sqrt(2.0))
    assert _ZIG_R * fs[1] + tail == pytest.approx(_ZIG_V, rel=1e-10)


def _world_draws(seed, n):
    fn = flight_library("double").lib.rl_world_normal_draws
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_ulonglong, ctypes.c_long, ctypes.c_void_p]
    out = np.empty(n)
    assert fn(seed, n, out.ctypes.data) == 0
    return out


@pytest.mark.parametrize("latency", [0, 2])
def test_measurements_are_state_plus_bias_plus_the_documented_noise_stream(latency):
    from rotorloss import scenarios as sc
    from rotorloss.failure_case import FailureCase
    from rotorloss.simulator import Simulator
    sigma = (1e-3, 4e-3, 0.0, 6e-3)   # attitude, rate, position (ideal: no draw), velocity
    bias = [0.003, -0.002, 0.001]
    seed = 987654321
    sim = Simulator(FailureCase(3), world={"noise_attitude": sigma[0], "noise_rate": sigma[1],
                                           "noise_position": sigma[2], "noise_velocity": sigma[3],
                                           "gyro_bias": bias, "latency_samples": latency,
                                           "seed": seed, "tau_motor": 0.02})
    x0 = sc.failure_initial_state()
    r = sim.run(0.4, x0=x0, outer={"target": tuple(x0[6:9])}, failure={"t_fail": 0.1, "detect_delay": 0.05},
                measurements=True)
    assert r.status == "ok" and r.measurements.shape[0] == 401
    states = r.log[:, 1:13]
    stream = _Stream(seed)
    sensed = np.empty_like(states)
    for k in range(states.shape[0]):
        for j in range(12):
            s = sigma[j // 3]
            n = s * stream.gauss() if s > 0.0 else 0.0
            sensed[k, j] = (states[k, j] + bias[j - 3] + n) if 3 <= j < 6 else states[k, j] + n
    seen = np.array([sensed[max(k - latency, 0)] for k in range(states.shape[0])])
    np.testing.assert_array_equal(r.measurements, seen)


def test_the_world_draws_are_the_documented_stream_through_every_path():
    """The world's first 30,000 draws equal the stream re-implemented here, bit for bit,
    with rectangles, wedges and tails all taken."""
    seed = 20001
    got = _world_draws(seed, 30000)
    stream = _Stream(seed)
    extra = {"n": 0}
    uniform = stream._uniform

    def counted():  # the extra uniforms: one per wedge test, two per tail attempt
        extra["n"] += 1
        return uniform()
    stream._uniform = counted
    expected, tails, wedges = np.empty(got.size), 0, 0
    for k in range(got.size):
        before = extra["n"]
        expected[k] = stream.gauss()
        if abs(expected[k]) > _ZIG_R:
            tails += 1
        elif extra["n"] > before:
            wedges += 1
    np.testing.assert_array_equal(got, expected)
    assert tails >= 8 and wedges >= 500


def test_noise_distribution_is_standard_normal():
    """Two million draws: Kolmogorov-Smirnov, 200 equiprobable bins, moments, sign balance."""
    from scipy import stats
    z = _world_draws(7, 2_000_000)
    assert stats.kstest(z, "norm").pvalue > 1e-3
    edges = stats.norm.ppf(np.linspace(0.0, 1.0, 201))
    counts, _ = np.histogram(z, bins=edges)
    assert stats.chisquare(counts).pvalue > 1e-3
    assert abs(z.mean()) < 4.0 / math.sqrt(z.size) and abs(z.std() - 1.0) < 3e-3
    assert abs(stats.skew(z)) < 0.01 and abs(stats.kurtosis(z)) < 0.02
    assert stats.binomtest(int(np.sum(z > 0)), z.size, 0.5).pvalue > 1e-3
    assert stats.ks_2samp(z[z > 0], -z[z < 0]).pvalue > 1e-3   # both halves alike


def test_noise_distribution_beyond_r_is_the_normal_tail():
    """The draws beyond r come from the tail routine alone: their mass is P(|N| > r), and
    their shape the normal's truncated at r (not the exponential it is sampled from)."""
    from scipy import stats
    z = _world_draws(11, 10_000_000)
    t = np.abs(z[np.abs(z) > _ZIG_R])
    p_tail = math.erfc(_ZIG_R / math.sqrt(2.0))   # 5.8e-4: ~5,800 expected
    assert stats.binomtest(t.size, z.size, p_tail).pvalue > 1e-3
    tail = stats.truncnorm(_ZIG_R, np.inf)
    assert stats.kstest(t, tail.cdf).pvalue > 1e-3
    # the mean excess over r: 0.2547 for the normal's tail, 0.2905 for the unrejected exponential
    assert abs(t.mean() - tail.mean()) < 4.0 * tail.std() / math.sqrt(t.size)
    # and just below r the layers' own draws continue the same density (no step at r)
    near = np.abs(z[(np.abs(z) > _ZIG_R - 0.3) & (np.abs(z) <= _ZIG_R)])
    assert stats.kstest(near, stats.truncnorm(_ZIG_R - 0.3, _ZIG_R).cdf).pvalue > 1e-3
