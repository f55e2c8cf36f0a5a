import json

import pytest

from worker.sim.show import load_athlete, show_model


@pytest.mark.parametrize("name", ["ergometer", "ergometer-free", "track", "ergometer-minimal"])
def test_show_model_writes_png_and_table(tmp_path, name):
    out = tmp_path / f"{name}.png"
    text = show_model(name, None, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert name in text and "parameter vector p" in text


def test_athlete_file_json_and_yaml(tmp_path):
    data = {
        "sex": "female",
        "height_m": 1.70,
        "mass_kg": 64.0,
        "segments": {"thigh": {"length": 0.40}},
        "strength": {"left": {"knee": 0.9}},
    }
    j = tmp_path / "a.json"
    j.write_text(json.dumps(data))
    y = tmp_path / "a.yaml"
    y.write_text("sex: female\nheight_m: 1.70\nmass_kg: 64.0\nsegments:\n  thigh: {length: 0.40}\n")
    for f in (j, y):
        a = load_athlete(f)
        assert a.sex == "female" and a.segment_parameters()["thigh"].length == 0.40
    text = show_model("ergometer", j, tmp_path / "e.png")
    assert "female, 1.700 m, 64.0 kg" in text
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"height": 1.8}))
    with pytest.raises(ValueError):
        load_athlete(bad)
