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
Sphinx configuration of the user guide: MyST Markdown, as ROS 2's rosdoc2 builds it.

Build it as the suite does (warnings are errors): ``sphinx-build -W -b html docs docs/_build``.
"""
project = 'shimmy_ros'
author = 'The shimmy_ros authors'
copyright = '2026, ' + author

extensions = ['myst_parser']
source_suffix = {'.md': 'markdown'}
myst_heading_anchors = 3            # [text](page.md#a-heading) links resolve
exclude_patterns = ['_build']
html_theme = 'alabaster'            # Sphinx's own: no theme to install
html_title = 'shimmy_ros user guide'
