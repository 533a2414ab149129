"""Every name a node creates is relative (resolved in its namespace, so nodes started under
`-r __ns:=/cellN` do not cross), except the names that are global by ROS convention; the
parameter files configure relative topic names too.

An absolute name (`/plan_transport`) is the same in every namespace: two planners started under
/r1 and /r2 both served /plan_transport. test/system/test_two_cells.py runs two cells to show it
over DDS; this reads the names off the sources and the files.
"""

import pytest

from system.test_security import NODE_ENCLAVES, NODES, names_in_source
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.parameters import file_parameters

# Global by ROS convention: the simulated clock every node on use_sim_time follows, and the
# diagnostics the aggregator reads (each status names its node).
GLOBAL_NAMES = {"/clock", "/diagnostics"}


@pytest.mark.parametrize("source", sorted(NODE_ENCLAVES))
def test_a_node_creates_relative_names_but_the_global_ones(source):
    node_name, found = names_in_source(NODES / source)
    assert found, f"no names read off {source}"
    absolute = {name for _, name in found if name.startswith("/")}
    assert absolute <= GLOBAL_NAMES, f"{node_name} creates absolute names {sorted(absolute - GLOBAL_NAMES)}"


@pytest.mark.parametrize("config", sorted({c for _, c in NODE_ENCLAVES.values() if c}))
def test_the_parameter_files_name_relative_topics(config):
    topics = {key: value for key, value in file_parameters(CONFIG_DIR / config).items() if key.endswith("_topic")}
    absolute = {key: value for key, value in topics.items() if value.startswith("/")}
    assert not absolute, f"{config}: absolute topics {absolute} cross namespaces"
