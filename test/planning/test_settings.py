"""PlannerSettings: every field described with its unit and range, and the range enforced."""

import dataclasses

import pytest

from tray_transport.planning import PlannerSettings


@pytest.mark.parametrize("field", dataclasses.fields(PlannerSettings), ids=lambda f: f.name)
def test_every_setting_has_a_description_a_unit_and_a_range_holding_its_default(field):
    metadata = field.metadata
    assert metadata["description"] and isinstance(metadata["unit"], str)
    low, high = metadata["range"]
    if low is not None:
        assert low <= field.default <= high
        bad = low - abs(low) - 1 if isinstance(field.default, float) or low > 0 else low - 1
        with pytest.raises(ValueError, match=field.name):
            PlannerSettings(**{field.name: type(field.default)(bad)})
        with pytest.raises(ValueError, match=field.name):
            PlannerSettings(**{field.name: type(field.default)(high * 2 + 1)})


def test_line_search_fractions_must_be_fractions():
    with pytest.raises(ValueError, match="line_search_fractions"):
        PlannerSettings(line_search_fractions=(1.0, 1.5))
    with pytest.raises(ValueError, match="line_search_fractions"):
        PlannerSettings(line_search_fractions=())
    assert PlannerSettings(line_search_fractions=[1, 0.5]).line_search_fractions == (1.0, 0.5)
