"""A campaign plan from a dispersions text, for tests that fly a few drawn flights."""
from rotorloss.campaign import dispersions as dsp
from rotorloss.campaign.plan import Plan


def plan_from_toml(tmp_path, text, n, seed, duration, **kw):
    """Plan of ``n`` rotor-2 failure flights drawn from the dispersions ``text``."""
    f = tmp_path / "d.toml"
    f.write_text(text)
    return Plan(scenarios=["failure"], rotors=[2], n=n, seed=seed, duration=duration,
                dispersions=dsp.load(f), **kw)
