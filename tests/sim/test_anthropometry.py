import pytest

from worker.sim.anthropometry import BILATERAL, AthleteBody, SegmentOverride


@pytest.mark.parametrize("sex", ["male", "female"])
@pytest.mark.parametrize(("height", "mass"), [(1.62, 58.0), (1.80, 90.0), (1.95, 105.0)])
def test_segment_masses_sum_to_body_mass(sex, height, mass):
    a = AthleteBody(sex=sex, height_m=height, mass_kg=mass)
    assert a.total_segment_mass() == pytest.approx(mass, rel=1e-3)


def test_masses_sum_with_measured_overrides():
    a = AthleteBody(mass_kg=88.0, segments={"thigh": SegmentOverride(mass=11.0)})
    segs = a.segment_parameters()
    assert segs["thigh"].mass == 11.0
    assert a.total_segment_mass() == pytest.approx(88.0, rel=1e-12)


def test_lengths_scale_with_height_and_inertia_with_mass_length_squared():
    a, b = AthleteBody(height_m=1.70, mass_kg=70.0), AthleteBody(height_m=1.87, mass_kg=77.0)
    sa, sb = a.segment_parameters(), b.segment_parameters()
    for n in sa:
        assert sb[n].length / sa[n].length == pytest.approx(1.1)
        assert sb[n].inertia / sa[n].inertia == pytest.approx(1.1 * 1.1**2)


def test_proportions_are_human():
    s = AthleteBody(height_m=1.80).segment_parameters()
    leg = s["thigh"].length + s["shank"].length
    assert 0.75 < leg < 0.95  # hip-to-ankle ~ 0.47-0.5 of stature
    assert s["thigh"].mass > s["shank"].mass > s["foot"].mass
    for n in BILATERAL:
        assert 0 < s[n].com < s[n].length


def test_override_length_and_unknown_fields():
    a = AthleteBody(segments={"shank": {"length": 0.47}})
    assert a.segment_parameters()["shank"].length == 0.47
    with pytest.raises(ValueError):
        AthleteBody.model_validate({"sex": "male", "weight": 80})
    with pytest.raises(ValueError):
        AthleteBody(segments={"tail": SegmentOverride(mass=1.0)})


# de Leva (1996) Table 4 also lists the whole trunk CERV-MIDH as one segment (CM from CERV,
# sagittal radius, % of length): male 51.38 / 32.8, female 49.64 / 30.7 (reproduced in
# BMClab/BMC data/BSP_ZdeLeva.txt). Stacking the three sub-segments CERV-XYPH, XYPH-OMPH,
# OMPH-MIDH along one line (parallel-axis theorem) must give back that row, so the three
# sub-segment rows must be mutually consistent with it.
@pytest.mark.parametrize(
    ("sex", "cm_pct", "r_pct"), [("male", 51.38, 32.8), ("female", 49.64, 30.7)]
)
def test_trunk_sub_segments_compose_to_de_leva_whole_trunk(sex, cm_pct, r_pct):
    s = AthleteBody(sex=sex, height_m=1.75, mass_kg=70.0).segment_parameters()
    parts = [s["upper_trunk"], s["mid_trunk"], s["lower_trunk"]]
    starts = [0.0, parts[0].length, parts[0].length + parts[1].length]
    length = sum(p.length for p in parts)
    mass = sum(p.mass for p in parts)
    com = sum(p.mass * (x0 + p.com) for p, x0 in zip(parts, starts, strict=True)) / mass
    inertia = sum(
        p.inertia + p.mass * (x0 + p.com - com) ** 2 for p, x0 in zip(parts, starts, strict=True)
    )
    assert 100 * com / length == pytest.approx(cm_pct, abs=1.0)
    assert 100 * (inertia / mass) ** 0.5 / length == pytest.approx(r_pct, abs=0.5)
