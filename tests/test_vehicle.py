import pytest

from rotorloss import PARAMETER_TABLE, Vehicle, VehicleError


def test_paper_vehicle():
    v = Vehicle.paper()
    assert v.params.tolist() == [0.5, 9.81, 5.9e-3, 1.16e-2, 0.255, 2.4e-3, 6e-3, 6e-3, 1.5e-5, 3.13e-5]
    assert v.spin_rate == pytest.approx(1.962)
    assert "ASSUMPTION" in PARAMETER_TABLE["IR"].provenance
    assert "ASSUMPTION" in v.describe()


@pytest.mark.parametrize("change,message", [
    ({"m": 0.0}, "m must be positive"),
    ({"Ixx": -1e-3}, "Ixx must be positive"),
    ({"Izz": 0.0}, "Izz must be positive"),
    ({"d": 0.0}, "d must be positive"),
    ({"kr": 0.0}, "kr must be positive"),
    ({"f_max": 2.0}, "cannot hover"),
    ({"f_min": 5.0}, "f_min"),
    ({"m": float("nan")}, "finite"),
])
def test_validation(change, message):
    with pytest.raises(VehicleError, match=message):
        Vehicle.paper(**change)


def write(tmp_path, text):
    p = tmp_path / "v.toml"
    p.write_text(text)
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
])
def test_toml_errors(tmp_path, text, message):
    with pytest.raises(VehicleError, match=message):
        Vehicle.from_toml(write(tmp_path, text))


def test_toml_missing_file(tmp_path):
    with pytest.raises(VehicleError, match="not found"):
        Vehicle.from_toml(tmp_path / "nope.toml")
