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

"""The read-only commands (info, report, identify) run in-process, as the tests call them."""
import contextlib
import io

from shimmy_ros.cli import identify, report

TOOLS = {'info': report.info_main, 'report': report.main, 'identify': identify.main}


def run_tool(command: str, *args) -> tuple:
    """(exit code, stdout, stderr) of ``shimmy COMMAND ARGS``; an exception fails the test."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = TOOLS[command]([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()
