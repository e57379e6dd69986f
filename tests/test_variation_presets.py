"""Variation presets and variation files: what `--variation NAME|FILE` will load, and its errors."""

import json

import pytest

import tasks
from tasks.variation import PRESETS, Variation, load_variation


def test_every_preset_is_a_valid_variation_with_its_reason():
    for name, (variation, why) in PRESETS.items():
        assert isinstance(variation, Variation) and len(why) > 20, name
        assert load_variation(name) == variation
    assert PRESETS["nominal"][0].is_nominal


def test_a_variation_file_with_a_preset_and_overrides(tmp_path):
    path = tmp_path / "lab.json"
    path.write_text(json.dumps({"preset": "ball", "friction": 0.2}))
    v = load_variation(path)
    assert v.friction == 0.2 and v.ball_mass == PRESETS["ball"][0].ball_mass


def test_tasks_load_takes_a_preset_name():
    env = tasks.load("training", seed=0, variation="ball")
    preset = PRESETS["ball"][0]
    nominal_mass = env.physics.model.body("ball").mass[0]
    drawn = []
    for _ in range(5):
        env.reset()
        scales = env.task.physics_scales
        # The ball preset's spreads, and nothing else: friction and the motors stay nominal.
        assert scales["friction"] == scales["actuator_strength"] == 1.0, scales
        assert abs(scales["ball_mass"] - 1) <= preset.ball_mass and abs(scales["ball_damping"] - 1) <= preset.ball_damping
        assert env.physics.model.body("ball").mass[0] == pytest.approx(nominal_mass * scales["ball_mass"], rel=1e-12)
        drawn.append(scales["ball_mass"])
    assert len(set(drawn)) == 5  # drawn afresh at each reset


@pytest.mark.parametrize("content, message", [
    ("{not json", r"variation file .*bad\.json: not readable JSON"),
    ("[1, 2]", r"variation file .*bad\.json: expected a JSON object"),
    ('{"ball_mass": 0.9}', r"variation file .*bad\.json: variation\.ball_mass must be <= 0\.5"),
    ('{"gravity": 0.1}', r"variation file .*bad\.json: variation: unknown field\(s\) \['gravity'\]"),
    ('{"preset": "moon"}', r"variation file .*bad\.json: field 'preset': unknown preset 'moon'"),
    ('{"friction": "high"}', r"variation file .*bad\.json: variation\.friction must be a finite number"),
    ('{"position_noise": 1e308}', r"variation file .*bad\.json: variation\.position_noise must be <= 4\.5 \(m, the "
                                  r"field's length: a larger noise means nothing more\), got 1e\+308"),
    ('{"heading_noise": 4}', r"variation file .*bad\.json: variation\.heading_noise must be <= 3\.142 \(rad, half a "
                             r"turn"),
])
def test_a_malformed_variation_file_gets_one_clear_line(tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=message) as err:
        load_variation(path)
    assert "\n" not in str(err.value)


def test_an_unknown_preset_or_missing_file():
    with pytest.raises(ValueError, match=r"unknown variation preset 'mars'; expected one of \['actuators'"):
        load_variation("mars")
    with pytest.raises(ValueError, match="variation file not found: nowhere.json"):
        load_variation("nowhere.json")


def test_the_behaviour_cli_exits_2_on_a_bad_variation(capsys):
    from tasks.behaviors import main

    assert main(["--episodes", "1", "--variation", "mars"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown variation preset 'mars'" in err


def test_the_noise_bounds_themselves_are_accepted():
    from tasks.variation import MAX_NOISE, Variation

    assert Variation(**MAX_NOISE).position_noise == 4.5  # the field's length


HUGE = "1" * 400  # an int JSON reads, which no float holds


@pytest.mark.parametrize("content, message", [
    (f'{{"friction": {HUGE}}}', r"variation\.friction must be <= 0\.5 \(a relative spread\), got 1111"),
    (f'{{"position_noise": {HUGE}}}', r"variation\.position_noise must be <= 4\.5 \(m, the field's length"),
    ('{"friction": ' + "1" * 5000 + "}", r"not readable JSON \(Exceeds the limit \(4300 digits\)"),
    ('{"preset": ["x"]}', r"field 'preset': expected a preset name, one of \['actuators', .*\], got \['x'\]"),
    ('{"preset": {}}', r"field 'preset': expected a preset name, one of \['actuators', .*\], got \{\}"),
])
def test_a_huge_number_or_a_preset_that_is_no_name_is_one_clear_line(tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=r"variation file .*bad\.json: " + message) as err:
        load_variation(path)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("content, message", [
    (f'{{"friction": {HUGE}}}', "variation.friction must be <= 0.5"),
    ('{"preset": ["x"]}', "field 'preset': expected a preset name"),
])
def test_the_behaviour_cli_exits_2_on_a_huge_number_or_a_bad_preset(tmp_path, capsys, content, message):
    from tasks.behaviors import main

    path = tmp_path / "v.json"
    path.write_text(content)
    assert main(["--episodes", "1", "--variation", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err, err


def test_numpy_scalars_are_numbers_and_become_plain_floats():
    import numpy as np

    v = Variation.coerce({"friction": np.float32(0.25), "ball_mass": np.int64(0), "heading_noise": np.float64(0.1)})
    assert (v.friction, v.ball_mass, v.heading_noise) == (0.25, 0, 0.1)
    assert all(type(getattr(v, name)) is float for name in ("friction", "ball_mass"))  # what json.dumps takes
    for bad in (np.bool_(True), True, np.float32("nan")):
        with pytest.raises(ValueError, match="variation.friction must be a finite number"):
            Variation(friction=bad)
