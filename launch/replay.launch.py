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
A recording republished, for a controller under test.

`ros2 launch shimmy_ros replay.launch.py file:=run.mcap`: the replay sends the recorded fork_rate
(by default) at its recorded pace, and a controller beside it answers on steer_torque.

    ros2 launch shimmy_ros replay.launch.py file:=run.mcap lambda:=573.9 rate:=2.0
    ros2 launch shimmy_ros replay.launch.py file:=run.mcap controller:=false topics:="['*']"
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from shimmy_ros import table
from shimmy_ros.nodes.launch_signals import signal_children_without_reaping
import yaml

REPLAY = table.for_node('replay')


def _nodes(context):
    get = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    ns = get('namespace')
    replay = {r.name: yaml.safe_load(get(r.name)) for r in REPLAY if get(r.name) != ''}
    replay.setdefault('topics', ['/fork_rate', '/joint_states'])
    actions = [Node(package='shimmy_ros', executable='replay', name='replay', namespace=ns,
                    parameters=[replay], output='screen', emulate_tty=True)]
    if yaml.safe_load(get('controller')):
        ctl = {'lambda': float(yaml.safe_load(get('lambda')))}
        actions.append(Node(package='shimmy_ros', executable='controller', name='controller',
                            namespace=ns, parameters=[ctl], output='screen', emulate_tty=True))
    return actions


def generate_launch_description():
    # on Python < 3.13, launch's second SIGINT after a terminal's Ctrl-C would reap a node
    # that had ended already and report it 'died, exit code 255' (CPython gh-87744)
    signal_children_without_reaping()
    args = [DeclareLaunchArgument(r.name, default_value='',
                                  description=f'replay: {r.full_description()} (default '
                                              f'{r.default!r})')
            for r in REPLAY if r.name != 'topics']
    args += [
        DeclareLaunchArgument('topics', default_value='',
                              description='replay: topics to republish, fnmatch patterns '
                                          "(default ['/fork_rate', '/joint_states'])"),
        DeclareLaunchArgument('controller', default_value='true',
                              description='Start a controller that answers the replayed '
                                          'fork_rate'),
        DeclareLaunchArgument('lambda', default_value=str(table.BY_NODE[('controller',
                                                                         'lambda')].default),
                              description='controller: damping gain [N m s/rad]'),
        DeclareLaunchArgument('namespace', default_value='', description='Namespace'),
    ]
    return LaunchDescription(args + [OpaqueFunction(function=_nodes)])
