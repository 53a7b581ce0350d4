import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rotorloss import PARAMETER_TABLE, Vehicle, VehicleError
from rotorloss.vehicle import MAX_SPIN_RATE, PHYSICAL_RANGE


def test_paper_vehicle():
    v = Vehicle.paper()
    assert v.params.tolist() == [0.5, 9.81, 5.9e-3, 1.16e-2, 0.255, 2.4e-3, 6e-3, 6e-3, 1.5e-5, 3.13e-5]
    assert v.spin_rate == pytest.approx(1.962)
    assert "ASSUMPTION" in PARAMETER_TABLE["IR"].provenance
    assert "ASSUMPTION" in v.describe()


def test_every_key_has_a_range_that_holds_the_paper_vehicle():
    assert set(PHYSICAL_RANGE) == set(PARAMETER_TABLE)
    for k, (lo, hi) in PHYSICAL_RANGE.items():
        assert lo <= PARAMETER_TABLE[k].value <= hi, k


@pytest.mark.parametrize("change,message", [
    ({"m": 0.0}, "m = 0 kg is outside its physical range"),
    ({"Ixx": -1e-3}, r"Ixx = -0.001 kg m\^2 is outside"),
    ({"Izz": 0.0}, r"Izz = 0 kg m\^2 is outside"),
    ({"d": 0.0}, "d = 0 m is outside"),
    ({"kr": 0.0}, "kr = 0 N m s is outside"),
    ({"f_max": 2.0}, "cannot hover"),
    ({"f_min": 5.0}, "f_min"),
    ({"f_min": 1.23}, "too high to hover"),      # 4 x 1.23 N = 4.92 N >= m g = 4.905 N
    ({"m": float("nan")}, "finite"),
    ({"m": float("inf")}, "finite"),
    ({"m": True}, "must be a number"),
    ({"m": "0.5"}, "must be a number"),
    ({"m": 10**400}, "out of range"),
    ({"m": 1e300}, "physical range"),
    ({"kr": 1e-300}, "physical range"),
    ({"Izz": 1.3e-2}, "no rigid body"),          # Izz > Ixx + Iyy = 1.18e-2
    ({"kr": 1e-4}, "hover spin"),                # |r_bar| = 0.5 9.81 2.4e-3 / 1e-4 = 118 rad/s
    ({"name": ""}, "vehicle name"),
    ({"name": "a\nb"}, "vehicle name"),
])
def test_validation(change, message):
    with pytest.raises(VehicleError, match=message):
        Vehicle.paper(**change)


@pytest.mark.parametrize("key", sorted(PHYSICAL_RANGE))
def test_each_key_is_refused_outside_its_range(key):
    lo, hi = PHYSICAL_RANGE[key]
    below = lo / 2 if lo > 0 else -1e-3
    for bad in (below, hi * 2):
        with pytest.raises(VehicleError, match=f"{key} = .* outside its physical range"):
            Vehicle.paper(**{key: bad})


@pytest.mark.parametrize("key", sorted(PHYSICAL_RANGE))
def test_range_edges_are_not_refused_by_the_range_check(key):
    """The range is inclusive: an edge value may still fail a relation between
    keys (hover, spin, inertia), never the range check itself."""
    for edge in PHYSICAL_RANGE[key]:
        try:
            Vehicle.paper(**{key: edge})
        except VehicleError as e:
            assert "physical range" not in str(e), e


def test_spin_limit_is_the_documented_formula():
    # kr at which m g d / kr equals the limit, for the paper's m, g, d: just above it flies
    kr_edge = 0.5 * 9.81 * 2.4e-3 / MAX_SPIN_RATE
    Vehicle.paper(kr=kr_edge * 1.001)
    with pytest.raises(VehicleError, match="hover spin"):
        Vehicle.paper(kr=kr_edge * 0.999)


def test_replace_refuses_unknown_keys():
    with pytest.raises(VehicleError, match="unknown vehicle parameter"):
        Vehicle.paper().replace(mass=1.0)


def write(tmp_path, text, name="v.toml"):
    p = tmp_path / name
    p.write_text(text) if isinstance(text, str) else p.write_bytes(text)
    return p


def full_toml(**override):
    vals = {k: p.value for k, p in PARAMETER_TABLE.items()} | override
    return "\n".join(f"{k} = {v!r}" for k, v in vals.items())


def test_toml_roundtrip(tmp_path):
    v = Vehicle.from_toml(write(tmp_path, 'name = "mine"\n' + full_toml(m=0.6)))
    assert v.name == "mine" and v.m == 0.6


def test_toml_extends_paper(tmp_path):
    v = Vehicle.from_toml(write(tmp_path, 'extends = "paper"\nf_max = 4.0\n'))
    assert v.f_max == 4.0 and v.m == 0.5


@pytest.mark.parametrize("text,message", [
    ("m = 0.5\n", "missing key"),
    (full_toml() + "\nmass = 1\n", "unknown key"),
    (full_toml(m="heavy"), "must be a number"),
    ("m = [", "not valid TOML"),
    ('extends = "paper"\nf_max = 2.0\n', "cannot hover"),
    ('extends = "paper"\nm = 1' + "0" * 400 + "\n", "m = .* is out of range"),
    ('extends = "paper"\nm = true\n', "m must be a number"),
    ('extends = "paper"\nm = "0.5"\n', "m must be a number"),
    ('extends = "paper"\nm = nan\n', "m must be a finite number"),
    ('extends = "paper"\nm = inf\n', "m must be a finite number"),
    ('extends = "paper"\nm = -inf\n', "m must be a finite number"),
    ('extends = "paper"\nm = 1e300\n', "physical range"),
    ('extends = "paper"\nkr = 1e-300\n', "physical range"),
    ('extends = "paper"\nm = [0.5]\n', "must be a number"),
    ('extends = "paper"\nm = 1979-05-27\n', "must be a number"),
    ('extends = "heavy"\n', "only 'paper' is known"),
    ('extends = "paper"\nname = 3\n', "name must be a string"),
    ('extends = "paper"\nm = ' + "[" * 5000 + "]" * 5000 + "\n", "not valid TOML"),
])
def test_toml_errors(tmp_path, text, message):
    with pytest.raises(VehicleError, match=message):
        Vehicle.from_toml(write(tmp_path, text))


@pytest.mark.parametrize("key", sorted(PHYSICAL_RANGE))
@pytest.mark.parametrize("value,message", [
    ("true", "must be a number"), ('"1"', "must be a number"), ("nan", "finite"), ("inf", "finite"),
    ("9" * 400, "out of range"), ("1e300", "physical range"), ("-1e300", "physical range"),
])
def test_each_key_refuses_non_numbers_and_absurd_values_in_toml(tmp_path, key, value, message):
    with pytest.raises(VehicleError, match=f"{key}.*{message}|{message}.*{key}"):
        Vehicle.from_toml(write(tmp_path, f'extends = "paper"\n{key} = {value}\n'))


def test_toml_file_problems(tmp_path):
    with pytest.raises(VehicleError, match="not found"):
        Vehicle.from_toml(tmp_path / "nope.toml")
    with pytest.raises(VehicleError, match="cannot read"):
        Vehicle.from_toml(tmp_path)
    with pytest.raises(VehicleError, match="larger than 1 MiB"):
        Vehicle.from_toml(write(tmp_path, "# " + "x" * (1 << 20) + "\n"))
    with pytest.raises(VehicleError, match="not valid TOML"):
        Vehicle.from_toml(write(tmp_path, b"m = \xff\xfe\n"))


_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-10**400, max_value=10**400).map(str),
    st.booleans().map(lambda b: "true" if b else "false"),
    st.text(max_size=12).map(lambda s: '"' + s.replace("\\", "").replace('"', "") + '"'),
    st.sampled_from(["[]", "[1.0]", "{}", "1979-05-27", "0x10", "1_000", "+inf", "-nan", "1e-300"]),
    st.floats(min_value=1e-6, max_value=10.0).map(repr),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.dictionaries(st.sampled_from(sorted(PARAMETER_TABLE)), _values, max_size=5), st.booleans())
def test_property_toml_loads_a_flyable_vehicle_or_refuses_in_one_line(tmp_path, entries, extends):
    text = ('extends = "paper"\n' if extends else "") + "".join(f"{k} = {v}\n" for k, v in entries.items())
    path = write(tmp_path, text)
    try:
        v = Vehicle.from_toml(path)
    except VehicleError as e:
        assert "\n" not in str(e) and len(str(e)) < 400
        return
    for k, (lo, hi) in PHYSICAL_RANGE.items():
        x = getattr(v, k)
        assert isinstance(x, float) and math.isfinite(x) and lo <= x <= hi
    assert v.f_min < v.f_max and 2 * v.f_max >= v.m * v.g and v.spin_rate <= MAX_SPIN_RATE


def test_name_of_80_printable_characters_and_the_rigid_body_bound_itself():
    """docs/guarantees.md: `name` is 1-80 printable characters; Izz <= Ixx + Iyy = 2 Ixx,
    the equality included (a flat body)."""
    Vehicle.paper(name="n" * 80)
    with pytest.raises(VehicleError, match="1 to 80 printable"):
        Vehicle.paper(name="n" * 81)
    v = Vehicle.paper()
    Vehicle.paper(Izz=2 * v.Ixx)
    with pytest.raises(VehicleError, match="no rigid body"):
        Vehicle.paper(Izz=2 * v.Ixx * (1 + 1e-6))


def test_a_floor_just_below_hover_is_a_vehicle():
    """4 f_min just below m g hovers (with every rotor at its floor): not refused."""
    Vehicle.paper(f_min=1.226)   # 4 x 1.226 N = 4.904 N < 4.905 N
