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
DDS discovery of the rig's processes: Fast DDS participants announce themselves every 0.5 s.

A participant created after another's first announcements were over (the rig's recorder,
started beside the rig; ``shimmy param`` asking a running plant) was found only at the
other's next periodic announcement: Fast DDS's default period is 3 s. Measured on loopback
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``): a rig's first step came 2.9 s after its
recorder's subscriptions were made in 6 of 6 start-ups, and a subscriber started 1 s after
its publisher matched in 2.5 s; with this profile (``fastdds_profile.xml``: the period
0.5 s, nothing else changed) in 0.01 to 0.45 s. The cost is a participant announcement
(about half a kilobyte) every 0.5 s instead of every 3 s.

Applied by every process of this package before it initialises rclpy
(:func:`announce_often`), only where the RMW is Fast DDS and no profiles file of the
user's is given: yours (``FASTRTPS_DEFAULT_PROFILES_FILE``) always wins.
"""
import os
from pathlib import Path
from typing import MutableMapping

#: the profile applied: the participant's announcement period 0.5 s, nothing else
PROFILE = Path(__file__).with_name('fastdds_profile.xml')
#: the variables by which Fast DDS (2.x, 3.x) is given a profiles file
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def announce_often(environ: MutableMapping[str, str] = os.environ) -> bool:
    """
    Give Fast DDS this package's profile, unless another RMW or a profile of yours is set.

    Call before rclpy is initialised (the processes started from here inherit it). Returns
    whether the profile was set.
    """
    if any(environ.get(name) for name in PROFILE_VARIABLES):
        return False
    if not environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp').startswith('rmw_fastrtps'):
        return False
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(PROFILE)
    return True
