"""The planner's model table takes the simulator's own law by name only, never as the current ('learned')."""

import numpy as np

from tray_transport.learning.friction_intake import FrictionModelTable
from tray_transport.physics.friction import SIM_TRUTH_NAME, FrictionModel, SampledFrictionScale


def model(name: str, value: float = 0.5) -> FrictionModel:
    return FrictionModel.learned(name, SampledFrictionScale([0.0, 1.0], [value, value]))


def test_the_oracle_arriving_last_does_not_become_the_learned_model():
    table = FrictionModelTable()
    table.offer(1, model("learned_glass"))
    table.offer(2, model(SIM_TRUTH_NAME))
    models, current = table.snapshot()
    assert current == "learned_glass" and SIM_TRUTH_NAME in models


def test_the_oracle_alone_leaves_no_current_model():
    table = FrictionModelTable()
    table.offer(1, model(SIM_TRUTH_NAME))
    assert table.snapshot()[1] is None


def test_a_full_table_drops_the_oldest_name_but_never_the_current_model():
    table = FrictionModelTable(max_models=2)
    table.offer(1, model("learned_pla"))
    table.offer(2, model(SIM_TRUTH_NAME))
    table.offer(3, model(SIM_TRUTH_NAME, 0.4))  # a newer oracle: still not current
    table.offer(4, model("other"))
    models, current = table.snapshot()
    assert current == "other" and set(models) == {SIM_TRUTH_NAME, "other"}
    table = FrictionModelTable(max_models=1)
    table.offer(1, model("learned_pla"))
    table.offer(2, model(SIM_TRUTH_NAME))  # would overflow: the oldest that is not current goes
    models, current = table.snapshot()
    assert current == "learned_pla" and set(models) == {"learned_pla"}
    assert np.isclose(models["learned_pla"].alpha(np.array([0.5]))[0][0], 0.5)
