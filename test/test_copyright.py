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
Copyright and licence headers, as ament_copyright checks them.

`ament_copyright` is not on PyPI. Where it is installed (a ROS 2 install, or pip-installed
from ament/ament_lint) the test runs it; elsewhere it applies the same rule itself: every
non-empty Python file opens (after a shebang) with a `Copyright YEAR NAME` line and the
Apache-2.0 header of ament_copyright's template, the licence package.xml declares and
LICENSE holds.
"""
import re
import subprocess
import xml.etree.ElementTree as ET

import pytest
from test_flake8 import PATHS, ROOT

#: ament_copyright/template/apache2_header.txt, the lines after the copyright notice
APACHE2_HEADER = """
Licensed under the Apache License, Version 2.0 (the "License");
you may not use this file except in compliance with the License.
You may obtain a copy of the License at

    http://www.apache.org/licenses/LICENSE-2.0

Unless required by applicable law or agreed to in writing, software
distributed under the License is distributed on an "AS IS" BASIS,
WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
See the License for the specific language governing permissions and
limitations under the License."""
COPYRIGHT = re.compile(r'Copyright (\(c\) )?\d{4}(-\d{4})?(, \d{4})* \S.*')


def python_files():
    out = subprocess.run(['git', 'ls-files', '*.py'], cwd=ROOT, capture_output=True,
                         text=True)
    if out.returncode == 0 and out.stdout.strip():
        return [ROOT / f for f in out.stdout.split()]
    return sorted(p for p in ROOT.rglob('*.py')
                  if not {'.venv', 'build', 'install', '.git'} & set(p.parts))


def header_problem(text):
    """Say what is wrong with a file's opening comment block ('' when nothing)."""
    lines = text.split('\n')
    if lines and lines[0].startswith('#!'):
        lines = lines[1:]
    block = []
    for line in lines:
        if not line.startswith('#'):
            break
        block.append(line[2:] if line.startswith('# ') else line[1:])
    if not block or not COPYRIGHT.fullmatch(block[0]):
        return 'could not find copyright notice'
    body = '\n'.join(block[1:])
    if body.strip('\n') != APACHE2_HEADER.strip('\n'):
        return 'the licence text is not the Apache-2.0 header'
    return ''


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright():
    try:
        from ament_copyright.main import main
    except ImportError:
        main = None
    if main is not None:
        assert main(argv=PATHS) == 0, 'Found errors'
    problems = [f'{p.relative_to(ROOT)}: {why}' for p in python_files()
                if p.read_text().strip() and (why := header_problem(p.read_text()))]
    assert not problems, '\n'.join(problems)


def test_licence_is_the_one_package_xml_declares():
    declared = ET.parse(ROOT / 'package.xml').getroot().findtext('license')
    assert declared == 'Apache-2.0'
    assert 'Apache License' in (ROOT / 'LICENSE').read_text()
    assert 'Version 2.0, January 2004' in (ROOT / 'LICENSE').read_text()


def test_header_check_can_fail():
    lines = ['Copyright 2026 The shimmy_ros authors'] + APACHE2_HEADER.split('\n')
    good = '\n'.join(f'# {line}' if line else '#' for line in lines) + '\n\n"""Doc."""\n'
    assert header_problem(good) == ''
    assert header_problem('#!/usr/bin/env python3\n' + good) == ''
    assert header_problem('"""Doc."""\n') == 'could not find copyright notice'
    assert header_problem(good.replace('Version 2.0', 'Version 3.0')) != ''
