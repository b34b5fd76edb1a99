"""KEY=VALUE options: JSON values where they parse, else the string; a bad pair is named."""

from __future__ import annotations

import pytest

from percussion_gym.options import key_value_options, option_value


def test_values_are_json_when_they_parse_else_strings():
    assert option_value("1.5") == 1.5 and option_value("[1, 2]") == [1, 2] and option_value("true") is True
    assert option_value("builtin:samba") == "builtin:samba" and option_value("") == ""
    assert key_value_options(["demo=builtin:samba", " n = 3", "x=a=b"]) == {"demo": "builtin:samba", "n": 3, "x": "a=b"}
    assert key_value_options(None) == {}


@pytest.mark.parametrize("pair", ["novalue", "=3", " =3"])
def test_a_pair_without_a_key_or_an_equals_sign_is_named(pair):
    with pytest.raises(ValueError) as raised:
        key_value_options(["ok=1", pair])
    assert raised.value.args[0] == pair
