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
Type hints: the public API of the physics' four rooms, study/ and testing/ is annotated.

model/, linear/, nonlinear/ and identification/, with study/ and testing/; and mypy agrees.

mypy runs from the project's own configuration (``[mypy]`` in setup.cfg), as a contributor
runs it: ``.venv/bin/mypy``.
"""
import ast
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
TYPED = ('model', 'linear', 'nonlinear', 'identification', 'study', 'testing')


def unannotated(path: Path) -> list:
    """Return the public functions and methods of a module that miss a parameter or return hint."""
    missing = []

    def visit(body, owner=''):
        for node in body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith('_'):
                visit(node.body, node.name + '.')
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if node.name.startswith('_') and node.name != '__init__':
                    continue
                a = node.args
                args = a.posonlyargs + a.args + a.kwonlyargs
                if owner and args and args[0].arg in ('self', 'cls'):
                    args = args[1:]
                bad = [x.arg for x in args + [a.vararg, a.kwarg] if x and x.annotation is None]
                if bad or (node.returns is None and node.name != '__init__'):
                    missing.append(f'{path.name}:{node.lineno} {owner}{node.name} {bad}')
    visit(ast.parse(path.read_text()).body)
    return missing


def test_every_public_function_has_its_type_hints():
    missing = [m for pkg in TYPED for f in sorted((ROOT / 'shimmy_ros' / pkg).glob('*.py'))
               for m in unannotated(f)]
    assert missing == []


def test_the_check_itself_finds_a_missing_hint(tmp_path):
    f = tmp_path / 'm.py'
    f.write_text('def ok(x: int) -> int:\n    return x\n\n\ndef bad(x):\n    return x\n\n\n'
                 'class C:\n    def m(self, y: float):\n        return y\n')
    assert unannotated(f) == ["m.py:5 bad ['x']", 'm.py:10 C.m []']


def test_mypy_agrees_with_the_hints():
    r = subprocess.run([sys.executable, '-m', 'mypy'], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0 and 'Success' in r.stdout, r.stdout + r.stderr
