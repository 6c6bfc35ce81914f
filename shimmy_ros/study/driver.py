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
Running a study to its table.

The batches not yet done go through an engine, each saved as it finishes, with a progress
bar of the runs done and the time left; then the table is joined.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import time
from typing import Callable, Optional

from shimmy_ros.study.checks import table_problem
from shimmy_ros.study.engines import Engine
from shimmy_ros.study.runner import run_batch
from shimmy_ros.study.spec import StudyError, StudySpec
from shimmy_ros.study.store import PartStore, read_table, stored_study


class Interrupted(Exception):
    """
    Ctrl-C, a lost engine or a full disk ended the study early; what finished is on disk.

    ``code``: the exit code: 130 for Ctrl-C, 1 for a failure.
    """

    def __init__(self, done: int, total: int, parts: Path, why: str, code: int = 1):
        super().__init__(f'{why}: {done} of {total} batches kept in {parts}; run the same '
                         'command with --resume to finish it')
        self.done, self.total, self.parts, self.code = done, total, parts, code


@dataclass
class Outcome:
    columns: dict
    seconds: float      #: wall time of this invocation [s]
    batches_run: int    #: batches simulated now (the rest came from an earlier --resume)
    #: what was found wrong on disk and done about it (a damaged part rerun), in words
    notes: list = field(default_factory=list)


def _progress(spec: StudySpec, already: int, enabled):
    from tqdm import tqdm
    done_runs = min(spec.size, already * spec.batch_size)
    return tqdm(total=spec.size, initial=done_runs, unit='runs', unit_scale=True,
                desc='study', disable=enabled, smoothing=0.1)


def run_study(spec: StudySpec, out: Path, engine: Engine, resume: bool = False,
              progress: Optional[bool] = None,
              say: Optional[Callable[[str], None]] = None) -> Outcome:
    """
    Run every batch of ``spec`` not yet in ``out``'s parts; write the table ``out``.

    ``progress``: None shows the bar on a terminal only (tqdm's rule), False never. ``say``:
    called with each note on what was found on disk (a damaged part rerun) before the runs.
    Raises :class:`Interrupted` on Ctrl-C or a failed engine, the finished batches kept.
    """
    if resume and finished(out):
        return _finished_outcome(spec, out)
    store = PartStore(out, spec, resume)
    done = store.done()
    if say is not None:
        for note in store.notes:
            say(note)
    todo = [i for i in range(spec.batches) if i not in done]
    t0 = time.perf_counter()
    bar = _progress(spec, len(done), None if progress is None else not progress)
    try:
        for pos, cols in engine.results(run_batch, [(spec, i) for i in todo]):
            store.save(todo[pos], cols)
            done.add(todo[pos])
            bar.update(len(cols['run']))
        columns = store.finish()
    except StudyError:   # a part found damaged as the table is joined: it says which
        raise
    except KeyboardInterrupt:
        raise Interrupted(len(done), spec.batches, store.dir, 'interrupted', 130) from None
    except OSError as exc:   # a full disk: the finished batches are whole, nothing half
        why = f'cannot write {exc.filename or out}: {exc.strerror or exc}'
        raise Interrupted(len(done), spec.batches, store.dir, why) from None
    except Exception as exc:   # a broken pool, a lost cluster: keep what finished
        why = f'the {engine.name} engine failed ({type(exc).__name__}: {exc})'
        raise Interrupted(len(done), spec.batches, store.dir, why) from None
    finally:
        bar.close()
    return Outcome(columns=columns, seconds=time.perf_counter() - t0, batches_run=len(todo),
                   notes=store.notes)


def finished(out: Path) -> bool:
    """Say if ``out`` is a finished table (it exists, and no unfinished parts beside it)."""
    out = Path(out)
    return out.exists() and not out.with_name(out.name + '.parts').exists()


def _finished_outcome(spec: StudySpec, out: Path) -> Outcome:
    """
    --resume of a finished table: nothing to run; its columns, if it is this study's.

    The table, its metadata and the study given must agree (:func:`table_problem`), or a
    StudyError says which disagrees.
    """
    stored = stored_study(out)
    if stored is None:
        raise StudyError(f'--resume: no study at {out}')
    if _without_runs(stored) != _without_runs(spec.to_dict()):   # (a count: checked below)
        raise StudyError(f'--resume: {out} is a finished table of another study (its '
                         'definition is in its metadata): give the same options, or none')
    cols, meta = read_table(out)
    problem = table_problem(spec, stored, cols, meta, str(out))
    if problem:
        raise StudyError(f'--resume: {problem}')
    return Outcome(columns=cols, seconds=0.0, batches_run=0)


def _without_runs(d: dict) -> dict:
    """Return a study's definition without its run count (which follows from the rest)."""
    return {k: v for k, v in d.items() if k != 'runs'}
