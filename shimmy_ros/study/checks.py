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
What makes a study's files one study: its parts, its table and its metadata agree.

An engineer who resumes a study after a crash expects every number in the table to belong
to the study it is labelled with, and nothing counted that was not computed. So:

- every batch file carries the digest of the study's definition (:func:`digest`, SHA-256 of
  its canonical JSON) it was computed for, and its run ids; a part is read whole and checked
  against the definition (its digest, its columns, its run ids ``batch_range(index)``) or it
  is named: damaged (unreadable, cut short) parts are rerun, a part of another study is
  refused (:class:`PartProblem`);
- a finished table's metadata carries the same digest; its rows are the runs 0 to N-1 of
  the definition, once each and in order, and its swept columns are the definition's values
  (:func:`table_problem`).
"""
from __future__ import annotations

import hashlib
from pathlib import Path
import zipfile

import numpy as np
from shimmy_ros.study.runner import FIGURES, FLAGS
from shimmy_ros.study.spec import StudySpec

#: the metadata key of the definition's digest (a Parquet schema's, a CSV sidecar's)
DIGEST_KEY = 'shimmy_study_digest'
#: the array of a batch file that holds the digest of the study it was computed for
PART_DIGEST = 'study_digest'
#: runs whose inputs are drawn again at once to check a table's columns against its study
CHUNK = 1_000_000


def digest(spec_dict: dict) -> str:
    """Return the SHA-256 (hex) of a study's definition (``StudySpec.to_dict()``)."""
    from shimmy_ros.wire import strict_json
    return hashlib.sha256(strict_json.dumps(spec_dict, sort_keys=True).encode()).hexdigest()


def columns_of(spec: StudySpec) -> set:
    """Return the names of the columns of the study's table (run, inputs, figures)."""
    return {'run', *spec.swept, *FIGURES}


class PartProblem(Exception):
    """A batch file that is not what its name says: ``damaged`` (rerun it) or of another study."""

    def __init__(self, text: str, damaged: bool):
        """``damaged``: True for a part to rerun, False for one of another study."""
        super().__init__(text)
        self.damaged = damaged


def read_part(path: Path, spec: StudySpec, index: int) -> dict:
    """
    Return the columns of batch file ``path`` (batch ``index`` of ``spec``), checked whole.

    Raises :class:`PartProblem` naming the file and what is wrong with it.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            cols = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise PartProblem(f'{path} is damaged ({type(exc).__name__}: {exc})', True) from None
    stamp = cols.pop(PART_DIGEST, None)
    if stamp is None:
        raise PartProblem(f'{path} has no study digest (written by an earlier version, or '
                          'damaged)', True)
    if str(stamp) != digest(spec.to_dict()):
        raise PartProblem(f'{path} was computed for another study (digest {str(stamp)[:12]}) '
                          f'than this one ({digest(spec.to_dict())[:12]}): its study.json was '
                          "changed, or the part is another study's", False)
    odd = columns_of(spec) ^ set(cols)   # missing, or not the study's
    start, stop = spec.batch_range(index)
    if odd:
        raise PartProblem(f"{path} is damaged (columns missing or not the study's: "
                          f'{", ".join(sorted(odd))})', True)
    if any(np.shape(v) != (stop - start,) for v in cols.values()) or \
            not np.array_equal(cols['run'], np.arange(start, stop)):
        raise PartProblem(f'{path} is damaged (not the runs {start} to {stop - 1} of batch '
                          f'{index})', True)
    return cols


def table_problem(spec: StudySpec, stored: dict, cols: dict, meta: dict,
                  where: str) -> str | None:
    """
    Say how a finished table disagrees with the definition in its metadata (None: it agrees).

    ``stored``: the definition as the metadata holds it; ``where``: the table's name. The
    metadata's run count and digest, the rows (runs 0 to N-1, each once, in order), the
    columns, and the swept columns' values are checked.
    """
    claimed = stored.get('runs', spec.size)
    if claimed != spec.size:
        return (f'{where}: its metadata says {claimed} runs, but the study it defines has '
                f'{spec.size}: the metadata was edited')
    stated = meta.get(DIGEST_KEY)
    d = digest(spec.to_dict())
    if stated is not None and stated != d:
        return (f"{where}: its metadata's study definition does not match the digest "
                f'beside it (the definition hashes to {d[:12]}, the digest says '
                f'{str(stated)[:12]}): the definition was edited')
    if 'run' not in cols:
        return f'{where}: no run column'
    n = len(cols['run'])
    if n != spec.size:
        return (f'{where}: {n} rows, but its study has {spec.size} runs (rows deleted or '
                'added, or the metadata changed)')
    if not np.array_equal(cols['run'], np.arange(spec.size)):
        wrong = int(np.argmax(cols['run'] != np.arange(spec.size)))
        return (f'{where}: row {wrong + 1} is run {int(cols["run"][wrong])}, not {wrong}: '
                'rows duplicated, deleted or reordered')
    missing = columns_of(spec) - set(cols)
    if missing:
        return f'{where}: columns {", ".join(sorted(missing))} are missing'
    kind = kind_problem(cols)
    if kind:
        return f'{where}: {kind}'
    for start in range(0, spec.size, CHUNK):   # (in chunks: a study of millions of runs)
        stop = min(spec.size, start + CHUNK)
        for name, values in spec.inputs(start, stop).items():
            if not np.array_equal(np.asarray(cols[name][start:stop], dtype=float), values):
                return (f"{where}: its {name} column is not its study's {name} values (the "
                        'table or its metadata was changed)')
    return None


def kind_problem(cols: dict) -> str | None:
    """
    Say which of a table's columns holds values of the wrong kind (None: none does).

    The flags (:data:`FLAGS`) are true or false, the rest are numbers: a Parquet table saved
    again with its shimmy column as floats, or k as text, gave a numpy traceback.
    """
    for name, values in cols.items():
        kind = np.asarray(values).dtype
        if name in FLAGS and kind.kind != 'b':
            return f'its {name} column holds {kind} values, not true or false'
        if name not in FLAGS and kind.kind not in 'iuf':
            return f'its {name} column holds {kind} values, not numbers'
    return None
