# Copyright 2026 The shimmy_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The rig as three processes: plant, controller and recorder.

`ros2 launch shimmy_ros rig.launch.py`. Every launch argument sets
the parameter of the same name; one left unset keeps the value of `params_file` (default: the
installed config/shimmy.yaml).

    ros2 launch shimmy_ros rig.launch.py lambda:=573.9 k:=30000 output:=run.mcap
    ros2 launch shimmy_ros rig.launch.py namespace:=rig2     # a second rig beside the first
    ros2 launch shimmy_ros rig.launch.py foxglove:=true      # and watch it in Foxglove
    ros2 launch shimmy_ros rig.launch.py rviz:=true          # and in RViz (where installed)
    ros2 launch shimmy_ros rig.launch.py --show-args
"""
import os

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from shimmy_ros import table
from shimmy_ros.nodes.launch_signals import signal_children_without_reaping
import yaml

#: launch arguments named as the parameters they set (the table's rows)
ARGS = table.launch_arguments()


def _value(text: str):
    return yaml.safe_load(text) if text != '' else None


def _nodes(context):
    get = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    ns = get('namespace')
    params_file = get('params_file')
    record = _value(get('record'))
    given = {r.name: _value(get(r.name)) for r in ARGS if get(r.name) != ''}
    files = [params_file] if params_file else []

    by_name = {r.name: r for r in ARGS}

    def overrides(node):
        return {k: v for k, v in given.items() if node in table.launch_nodes(by_name[k])}

    plant = overrides('plant')
    # the first step waits for the controller and the recorder to match: the file then
    # holds every state, as with `shimmy rig`
    plant.setdefault('wait_for_matches', 2 if record else 1)
    actions = [
        Node(package='shimmy_ros', executable='plant', name='plant', namespace=ns,
             parameters=files + [plant], output='screen', emulate_tty=True),
        Node(package='shimmy_ros', executable='controller', name='controller', namespace=ns,
             parameters=files + [overrides('controller')], output='screen', emulate_tty=True),
    ]
    if record:
        actions.append(Node(package='shimmy_ros', executable='recorder', name='recorder',
                            namespace=ns, parameters=files + [overrides('recorder')],
                            output='screen', emulate_tty=True))
    if _value(get('rviz')):
        actions += _rviz(ns)
    if _value(get('foxglove')):
        actions.append(Node(package='shimmy_ros', executable='foxglove', name='foxglove',
                            namespace=ns, parameters=files + [{'port': _value(get('port'))}],
                            output='screen', emulate_tty=True))
    return actions


def _installed(package: str) -> bool:
    try:
        get_package_share_directory(package)
        return True
    except PackageNotFoundError:
        return False


def _rviz(ns: str) -> list:
    """robot_state_publisher (the URDF, joint_states -> /tf) and RViz, where both are installed."""
    missing = [p for p in ('robot_state_publisher', 'rviz2') if not _installed(p)]
    if missing:
        return [LogInfo(msg=f'rviz:=true: {" and ".join(missing)} not installed here (a full ROS '
                            'install has them): the rig runs without RViz; Foxglove shows it '
                            'in 3D too (foxglove:=true)')]
    share = get_package_share_directory('shimmy_ros')
    with open(os.path.join(share, 'urdf', 'shimmy_rig.urdf')) as fh:
        urdf = fh.read()
    # the plant publishes /robot_description itself: robot_state_publisher's goes elsewhere
    return [Node(package='robot_state_publisher', executable='robot_state_publisher',
                 namespace=ns, parameters=[{'robot_description': urdf}],
                 remappings=[('robot_description', 'robot_state_publisher/robot_description')],
                 output='screen'),
            Node(package='rviz2', executable='rviz2', namespace=ns, output='screen',
                 arguments=['-d', os.path.join(share, 'config', 'rviz', 'shimmy.rviz')])]


def generate_launch_description():
    # on Python < 3.13, launch's second SIGINT after a terminal's Ctrl-C would reap a node
    # that had ended already and report it 'died, exit code 255' (CPython gh-87744)
    signal_children_without_reaping()
    share = get_package_share_directory('shimmy_ros')
    args = [
        DeclareLaunchArgument('params_file', default_value=os.path.join(share, 'config',
                                                                        'shimmy.yaml'),
                              description='Parameters file for all three nodes'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of the rig (two rigs side by side)'),
        DeclareLaunchArgument('record', default_value='true',
                              description='Start the recorder beside plant and controller'),
        DeclareLaunchArgument('foxglove', default_value='false',
                              description='Start the Foxglove bridge (shimmy foxglove) too'),
        DeclareLaunchArgument('port', default_value='8765',
                              description='TCP port of the Foxglove bridge'),
        DeclareLaunchArgument('rviz', default_value='false',
                              description='Start robot_state_publisher and RViz with the '
                                          "rig's URDF (where they are installed)"),
    ]
    for r in ARGS:
        args.append(DeclareLaunchArgument(
            r.name, default_value='',
            description=f'{table.launch_description_text(r)} (unset: the params_file value, '
                        f'default {r.default!r})'))
    return LaunchDescription(args + [OpaqueFunction(function=_nodes)])
