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
A ROS domain of one's own on this machine (no ROS import): for a test session, or one test.

Nodes in different domains never see each other. Two test runs at once (two terminals,
``pytest -n 2``) each take a domain id by an exclusive lock on
``<tmp>/shimmy_ros_domain_<id>.lock``, held until they give it back (or their process ends:
the lock goes with it), so they never share one.
"""
from __future__ import annotations

import fcntl
import os
import random
import tempfile
from typing import IO, Optional

#: the ids handed out (0, the ROS default, is left to everything else on the machine)
DOMAIN_IDS = range(1, 101)


class DomainClaim:
    """A domain id held by a lock file until :meth:`release`."""

    def __init__(self, domain_id: int, handle: Optional[IO]):
        self.domain_id = domain_id
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()   # closing the file drops the lock
            self._handle = None


def claim_domain() -> DomainClaim:
    """Take a ROS domain id no other claimant on this machine holds (RuntimeError: none free)."""
    ids = list(DOMAIN_IDS)
    random.Random(os.getpid() ^ id(ids)).shuffle(ids)
    folder = tempfile.gettempdir()
    for i in ids:
        handle = open(os.path.join(folder, f'shimmy_ros_domain_{i}.lock'), 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return DomainClaim(i, handle)
    raise RuntimeError(f'no free ROS domain id in {DOMAIN_IDS.start}-{DOMAIN_IDS.stop - 1}: '
                       'that many test sessions are running on this machine')
