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
The command examples of the README and the user guide, read from their ``bash`` blocks.

``test_docs`` runs each one as printed; a test that checks an example's numbers runs the
example itself, as printed with ``--json`` (:func:`example_args`), and test_docs names it.
"""
import json
from pathlib import Path
import re
import shlex
import subprocess

from support import SHIMMY

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / 'docs'
PAGES = sorted(DOCS.glob('*.md'))


def bash_lines(path: Path) -> list:
    """Return the command lines of the ``bash`` blocks of a Markdown file (comments cut)."""
    lines = []
    for block in re.findall(r'```bash\n(.*?)```', path.read_text(), re.S):
        for line in block.splitlines():
            line = line.split('  #')[0].strip()
            if line and not line.startswith(('#', 'export ', 'cd ', 'source ')):
                lines.append(line)
    return lines


def examples() -> list:
    """Return every command example of the README and the guide, without ``.venv/bin/``."""
    found = []
    for path in [ROOT / 'README.md', *PAGES]:
        for line in bash_lines(path):
            for part in line.split(' && '):
                part = re.sub(r'^([A-Z_]+=\S+ )+', '', part.strip())   # the environment
                part = part.removeprefix('.venv/bin/').replace(' &', '')
                if part not in found:
                    found.append(part)
    return found


def example_args(pattern: str) -> list:
    """Return the arguments after ``shimmy`` of the one example that ``pattern`` matches."""
    found = [line for line in examples() if re.search(pattern, line)]
    assert len(found) == 1, (pattern, found)
    return shlex.split(found[0])[1:]


def run_with_json(pattern: str, folder: Path) -> dict:
    """
    Run the example ``pattern`` matches as printed, with ``--json``, in ``folder``; its JSON.

    The files it writes (``--plot docs/...``) go to ``folder``: each must be there, not empty.
    """
    args = example_args(pattern)
    (folder / 'docs').mkdir(parents=True, exist_ok=True)
    r = subprocess.run(SHIMMY + args + ['--json'], cwd=folder, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    if '--plot' in args:
        assert (folder / args[args.index('--plot') + 1]).stat().st_size > 0
    return json.loads(r.stdout)
