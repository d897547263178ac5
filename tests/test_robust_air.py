"""[flight.air]: the four levels of issue 13 and one-line errors naming the key path."""

import pytest

from ras_mav.errors import MissionError
from ras_mav.robust import AIR_LEVELS, DEFAULT_AIR_LEVEL, Air, air_level, parse_air


def test_levels_are_the_issue_table():
    assert AIR_LEVELS["calm"] == Air(level="calm")
    light, moderate, strong = (AIR_LEVELS[k] for k in ("light", "moderate", "strong"))
    assert (light.wind_ne_mps2, light.gust_mps2, light.noise_pos_m, light.lag_s) == (
        (0.1, 0.05), 0.1, 0.01, 0.03)
    assert (moderate.wind_ne_mps2, moderate.gust_mps2, moderate.noise_pos_m,
            moderate.lag_s) == ((0.2, 0.1), 0.2, 0.02, 0.05)
    assert (strong.wind_ne_mps2, strong.gust_mps2, strong.noise_pos_m, strong.lag_s) == (
        (0.4, -0.3), 0.4, 0.05, 0.1)
    assert all(a.gust_tau_s == 2.0 for a in AIR_LEVELS.values())
    assert DEFAULT_AIR_LEVEL == "moderate"
    assert strong.wind_mps2 == pytest.approx(0.5)


def test_parse_defaults_levels_and_overrides():
    assert parse_air(None) == AIR_LEVELS["moderate"]
    assert parse_air({}) == AIR_LEVELS["moderate"]
    assert parse_air({"level": "light"}) == AIR_LEVELS["light"]
    air = parse_air({"level": "light", "lag_s": 0.1, "wind_ne_mps2": [0, -0.2]})
    assert (air.lag_s, air.wind_ne_mps2, air.gust_mps2, air.level) == (0.1, (0.0, -0.2), 0.1, "")
    explicit = parse_air({"wind_ne_mps2": [0.3, 0.0], "gust_mps2": 0, "gust_tau_s": 1,
                          "noise_pos_m": 0, "lag_s": 0})
    assert explicit == Air((0.3, 0.0), 0.0, 1.0, 0.0, 0.0, "")
    assert air_level("strong").level == "strong"
    with pytest.raises(KeyError, match="known: calm"):
        air_level("gale")
    with pytest.raises(ValueError):
        Air(gust_tau_s=0.0)


@pytest.mark.parametrize("table, key_path, expected", [
    ({"noise_pos_m": -0.1}, "flight.air.noise_pos_m", "a number >= 0"),
    ({"gust_mps2": -1}, "flight.air.gust_mps2", "a number >= 0"),
    ({"lag_s": -0.01}, "flight.air.lag_s", "a number >= 0"),
    ({"gust_tau_s": 0}, "flight.air.gust_tau_s", "a number > 0"),
    ({"windy": 1}, "flight.air.windy", "one of the keys"),
    ({"level": "gale"}, "flight.air.level", "one of ['calm', 'light', 'moderate', 'strong']"),
    ({"level": 3}, "flight.air.level", "one of"),
    ({"wind_ne_mps2": 0.2}, "flight.air.wind_ne_mps2", "[north, east]"),
    ({"wind_ne_mps2": [0.2, "x"]}, "flight.air.wind_ne_mps2", "[north, east]"),
    ({"noise_pos_m": "0.1"}, "flight.air.noise_pos_m", "a finite number"),
    ({"lag_s": True}, "flight.air.lag_s", "a finite number"),
    ({"lag_s": float("nan")}, "flight.air.lag_s", "a finite number"),
])
def test_bad_air_is_one_line_naming_the_key(table, key_path, expected):
    with pytest.raises(MissionError) as err:
        parse_air(table, "m.toml")
    text = str(err.value)
    assert text.startswith(f"m.toml: {key_path}: expected {expected}")
    assert "found" in text and "\n" not in text
    assert err.value.exit_status == 2


def test_air_must_be_a_table():
    with pytest.raises(MissionError, match=r"^m.toml: flight.air: expected a \[flight.air\] table"):
        parse_air("moderate", "m.toml")
