"""The workcells' launch files start transport_executor_node and give the driver's FollowJointTrajectory
action name to both ends: the mock serves and the executor calls the `follow_joint_trajectory_action`
argument, by default ur_robot_driver's scaled controller's relative name."""

import pytest

from system.test_launch_files import REPO, actions_of, stand_ins  # noqa: F401 - the fixture

ACTION = "scaled_joint_trajectory_controller/follow_joint_trajectory"


@pytest.mark.parametrize("name", ["workcell_ur.launch.py", "workcell_mock.launch.py", "transport_executor.launch.py"])
def test_the_controllers_action_is_an_argument_given_to_who_serves_and_who_calls_it(stand_ins, name):  # noqa: F811
    actions = actions_of(REPO / "launch" / name)
    arguments = {a.args[0]: a.kwargs for a in actions if type(a).__name__ == "DeclareLaunchArgument"}
    assert arguments["follow_joint_trajectory_action"]["default_value"] == ACTION
    users = {
        a.kwargs["name"]
        for a in actions
        if type(a).__name__ == "Node"
        for p in a.kwargs["parameters"]
        if isinstance(p, dict)
        and type(p.get("follow_joint_trajectory_action")).__name__ == "LaunchConfiguration"
        and p["follow_joint_trajectory_action"].args == ("follow_joint_trajectory_action",)
    }
    expected = {"transport_executor"} | ({"mock_ur5e_driver"} if "mock" in name else set())
    assert users == expected
