"""Every documented input range and work cap of the command line, at both ends.

The expected numbers are the ones docs/guarantees.md promises ("Inputs and
limits": the table of inputs and the work caps), written here from the
document, not read from the code.  Each bound is checked as given (accepted,
or refused for an open end) and just beyond it (refused), through the
command line's own parser (argument types and ranges), with nothing flown:
seconds, not minutes.
"""
import math

import pytest

from rotorloss.cli import build_parser
from rotorloss.cliargs import UsageError, parse_initial, parse_target
from rotorloss.limits import FlightBudget, LimitError, flight_budget

# docs/guarantees.md, "Inputs and limits": option -> (low, high, low_open)
SCALAR_OPTIONS = {
    "--duration": (0.0, 86400.0, True),       # 0 < T <= 86 400 s
    "--step": (1e-7, 0.01, False),            # 1e-7 <= dt <= 0.01 s
    "--rate": (1.0, 100000.0, False),         # 1 <= rate <= 100 000 Hz
    "--crossover": (1.0, 1000.0, False),      # 1 <= w <= 1000 rad/s
    "--fail-at": (0.0, 86400.0, False),       # 0 <= t <= 86 400 s
    "--detect-delay": (0.0, 60.0, False),     # 0 <= d <= 60 s
}
# --initial, by state: (bound, strict): |phi|, |theta| < 1.2 rad; |psi| <= 100 rad;
# |p|, |q| <= 50 and |r| <= 100 rad/s; |x|, |y| <= 10 000 m; |v*| <= 100 m/s
STATES = {"phi": (1.2, True), "theta": (1.2, True), "psi": (100.0, False), "p": (50.0, False),
          "q": (50.0, False), "r": (100.0, False), "x": (1e4, False), "y": (1e4, False),
          "vx": (100.0, False), "vy": (100.0, False), "vz": (100.0, False)}
REL = 1e-6                                    # "just beyond" a bound


def simulate_parses(option, value):
    """True if ``simulate OPTION VALUE`` gets through the argument parser."""
    try:
        args = build_parser().parse_args(["simulate", "--failed-rotor", "2", f"{option}={value!r}"])
    except UsageError:
        return False
    return getattr(args, option.lstrip("-").replace("-", "_")) == value


@pytest.mark.parametrize("option", sorted(SCALAR_OPTIONS))
def test_scalar_options_at_their_documented_ends(option):
    lo, hi, low_open = SCALAR_OPTIONS[option]
    assert simulate_parses(option, hi)
    assert not simulate_parses(option, hi * (1 + REL))
    assert simulate_parses(option, lo) is not low_open
    below = -REL if lo == 0.0 else lo * (1 - REL)
    assert not simulate_parses(option, below)
    if low_open:
        assert simulate_parses(option, REL * hi)


@pytest.mark.parametrize("state", sorted(STATES))
def test_initial_states_at_their_documented_ends(state):
    bound, strict = STATES[state]
    for sign in (1.0, -1.0):
        edge = sign * bound
        if strict:
            with pytest.raises(UsageError, match="tilt limit"):
                parse_initial(f"{state}={edge!r}")
            inside = sign * bound * (1 - REL)
            assert parse_initial(f"{state}={inside!r}") == {state: inside}
        else:
            assert parse_initial(f"{state}={edge!r}") == {state: edge}
            with pytest.raises(UsageError, match="outside its range"):
                parse_initial(f"{state}={edge * (1 + REL)!r}")


def test_initial_altitude_ends():
    """z >= 0 for --initial (the inner scenario has no ground), at most 10 000 m."""
    assert parse_initial("z=0") == {"z": 0.0}
    assert parse_initial("z=10000") == {"z": 1e4}
    with pytest.raises(UsageError, match="below ground"):
        parse_initial("z=-1e-9")
    with pytest.raises(UsageError, match="outside its range"):
        parse_initial(f"z={1e4 * (1 + REL)!r}")


def test_target_at_its_documented_ends():
    """|X|, |Y| <= 10 000 m, 0 < Z <= 10 000 m."""
    assert parse_target("-10000,10000,10000") == (-1e4, 1e4, 1e4)
    assert parse_target("10000,-10000,1e-9") == (1e4, -1e4, 1e-9)
    beyond = 1e4 * (1 + REL)
    for text in (f"{beyond!r},0,1", f"{-beyond!r},0,1", f"0,{beyond!r},1", f"0,{-beyond!r},1",
                 f"0,0,{beyond!r}"):
        with pytest.raises(UsageError, match="outside its range"):
            parse_target(text)
    with pytest.raises(UsageError, match="on the ground"):
        parse_target("0,0,0")


def test_a_huge_integer_state_names_its_size():
    """A 401-digit JSON integer is refused as out of range, naming its size."""
    n = 10 ** 400
    with pytest.raises(UsageError) as e:
        parse_initial(f'{{"x": {n}}}')
    assert f"about {len(str(n))} digits" in str(e.value)


# -- work caps: (samples + 1) x 40 columns x 8 bytes <= 2 GiB; RK4 steps <= 2 x 10^9 ---------

GIB = 1 << 30
BIG_MEMORY = 1 << 50          # so that the "half of this machine's memory" rule stays out of the way


def test_log_cap_is_2_gib_to_the_sample():
    rows_at_cap = 2 * GIB // (40 * 8)               # 6 710 886 rows fit exactly
    assert rows_at_cap * 40 * 8 <= 2 * GIB < (rows_at_cap + 1) * 40 * 8
    samples = rows_at_cap - 1
    at = flight_budget(samples / 1000.0, 1000.0, 5e-4)
    assert at.samples == samples and at.log_bytes == rows_at_cap * 320
    at.check(physical_memory=BIG_MEMORY)
    over = flight_budget((samples + 1) / 1000.0, 1000.0, 5e-4)
    with pytest.raises(LimitError, match="2 GiB cap"):
        over.check(physical_memory=BIG_MEMORY)
    over.check(allow_large=True, physical_memory=BIG_MEMORY)


def test_rk4_cap_is_2e9_steps_exactly():
    at = flight_budget(2000.0, 1000.0, 1e-6)        # 2e6 samples x 1000 steps
    assert at.rk4_steps == 2_000_000_000
    at.check(physical_memory=BIG_MEMORY)
    over = FlightBudget(samples=at.samples, steps_per_sample=at.steps_per_sample,
                        rk4_steps=at.rk4_steps + 1, log_bytes=at.log_bytes, csv_bytes=at.csv_bytes)
    with pytest.raises(LimitError, match="RK4 steps"):
        over.check(physical_memory=BIG_MEMORY)
    over.check(allow_large=True, physical_memory=BIG_MEMORY)


def test_steps_per_sample_hard_limit_is_1e6():
    """At most 10^6 RK4 steps per controller period, --allow-large or not."""
    flight_budget(1.0, 1.0, 1e-6).check(allow_large=True, physical_memory=BIG_MEMORY)
    with pytest.raises(LimitError, match="per controller sample"):
        flight_budget(1.0, 1.0, 1.0 / 1_000_001).check(allow_large=True, physical_memory=BIG_MEMORY)


def test_at_least_one_controller_period():
    flight_budget(1e-3, 1000.0, 5e-4)
    with pytest.raises(LimitError, match="shorter than one controller period"):
        flight_budget(0.4e-3, 1000.0, 5e-4)
    assert math.isclose(flight_budget(1e-3, 1000.0, 5e-4).samples, 1)


def test_whole_number_of_steps_within_the_simulators_tolerance():
    """flight_budget applies the simulator's rule (its docstring): a period within
    1e-6 steps of a whole number is accepted by the simulator (rotorloss.simulator:
    |Ts/dt - round(Ts/dt)| <= 1e-6), so the budget must accept it too, also for
    many steps per period; half a step is refused."""
    for n in (1, 1000, 100_000):
        step = 0.01 / (n + 0.5e-6)
        assert flight_budget(1.0, 100.0, step).steps_per_sample == n
        with pytest.raises(LimitError, match="whole number"):
            flight_budget(1.0, 100.0, 0.01 / (n + 0.5))


def test_sizes_are_named_in_binary_units():
    """Refusals name sizes in IEC units (1 KiB = 1024 B): the 2 GiB cap reads "2 GiB"."""
    from rotorloss.limits import _size
    assert _size(1023) == "1023 B" and _size(1024) == "1 KiB" and _size(1536) == "1.5 KiB"
    assert _size(1 << 20) == "1 MiB" and _size(2 << 30) == "2 GiB"


def test_a_value_option_at_the_end_is_left_for_argparse_to_refuse():
    """`simulate --target` (no value): one line, exit 2 - the negative-value joining
    must not look past the last argument."""
    from rotorloss.cliargs import join_negative_values
    assert join_negative_values(["simulate", "--target"], {"--target"}) == ["simulate", "--target"]
    assert join_negative_values(["--target", "-1,0,1"], {"--target"}) == ["--target=-1,0,1"]
    with pytest.raises(UsageError, match="expected one argument"):
        build_parser().parse_args(["simulate", "--failed-rotor", "2", "--target"])


def test_a_log_over_half_of_the_memory_is_refused_even_with_allow_large():
    """docs/guarantees.md: with --allow-large, a log larger than half of the machine's
    memory is refused; half of it exactly is not."""
    b = flight_budget(100.0, 1000.0, 5e-4)
    b.check(allow_large=True, physical_memory=2 * b.log_bytes)
    with pytest.raises(LimitError, match="half of this machine's memory"):
        b.check(allow_large=True, physical_memory=int(1.5 * b.log_bytes))
