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
Where a study's results go: batch files as they finish, then one table.

While a study runs, each finished batch is written at once to ``OUT.parts/`` (one ``.npz``
per batch, written to a temporary name and renamed, so a Ctrl-C or a lost worker never
leaves half a batch), beside ``study.json``, the study's definition. ``--resume`` reads
which batches are there and runs only the others; the definition must be the same. At the
end the batches are joined in run order into ``OUT``: Parquet (pyarrow) or CSV, by its
extension, with the study's definition, the units and the project version in the metadata,
and the parts are removed. A Parquet table keeps its metadata in its schema; a CSV table is
plain CSV (a header row, then one row a run: pandas, the csv module and a spreadsheet read it
as it is), its metadata beside it in ``OUT-metadata.json``, where the W3C's CSV on the Web
looks for a table's description (:func:`sidecar`). ``--resume`` and the summary of a
finished table read the study from there.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
import shutil

import numpy as np
from shimmy_ros import __version__, table
from shimmy_ros.study.checks import (digest, DIGEST_KEY, PART_DIGEST, PartProblem,
                                     read_part)
from shimmy_ros.study.runner import FIGURES
from shimmy_ros.study.spec import StudyError, StudySpec
from shimmy_ros.wire import strict_json

FORMATS = ('.parquet', '.csv')
#: the metadata whose values are JSON text in a Parquet schema (objects in a CSV's sidecar)
JSON_KEYS = ('shimmy_study', 'shimmy_units')


def units(spec: StudySpec) -> dict:
    """Return the unit of each column of the study's table."""
    out = {'run': ''}
    for n in spec.swept:
        out[n] = table.BY_NAME[n].unit
    out.update({n: u for n, (u, _) in FIGURES.items()})
    return out


def metadata(spec: StudySpec) -> dict:
    return {'shimmy_study': spec.to_json(), DIGEST_KEY: digest(spec.to_dict()),
            'shimmy_ros_version': __version__, 'shimmy_units': strict_json.dumps(units(spec))}


class PartStore:
    """The batches of one study on disk, beside its output file."""

    def __init__(self, out: Path, spec: StudySpec, resume: bool):
        self.out, self.spec = Path(out), spec
        if self.out.suffix not in FORMATS:
            raise StudyError(f'{out}: the table is .parquet or .csv')
        if self.out.suffix == '.parquet':
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                raise StudyError(f"{out}: Parquet needs pyarrow (pip install -e '.[study]'), "
                                 'or write a .csv') from None
        self.dir = self.out.with_name(self.out.name + '.parts')
        #: what was found wrong on disk and done about it (a damaged part rerun), in words
        self.notes: list = []
        #: the study.json written again from the study given (None: it was there)
        self._rewritten: Path | None = None
        self._open(resume)

    def _open(self, resume: bool) -> None:
        begun = self.dir / 'study.json'
        if resume:
            if not self.dir.exists():
                raise StudyError(f'--resume: no unfinished study at {self.dir}')
            if not begun.exists():   # each part carries its study's digest: checked by done()
                self._write_definition(begun)
                self._rewritten = begun
                self.notes.append(f'{begun} was missing: written again from the study given; '
                                  'each part is checked against it by its digest')
            if parts_study(self.dir) != self.spec.to_dict():
                raise StudyError(f'--resume: {self.dir} holds another study (its definition '
                                 f'is in {begun}): give the same options')
            return
        if self.dir.exists():
            raise StudyError(f'{self.dir} holds an unfinished study: --resume to finish it, '
                             'or remove it')
        try:
            self.dir.mkdir(parents=True)
            self._write_definition(begun)
        except OSError as exc:
            shutil.rmtree(self.dir, ignore_errors=True)   # new: nothing of it is left
            raise StudyError(f'{self.dir}: {exc.strerror or exc}') from None

    def _write_definition(self, begun: Path) -> None:
        begun.write_text(strict_json.dumps(self.spec.to_dict(), indent=1))

    def path(self, index: int) -> Path:
        return self.dir / f'batch_{index:06d}.npz'

    def done(self) -> set:
        """
        Return the batches on disk, each read whole and checked against the study.

        A damaged one (unreadable, cut short, not its runs) is removed, to be rerun, and a
        note says so; a part of another study, or a file of no batch, is a StudyError.
        """
        out = set()
        for p in sorted(self.dir.glob('batch_*.npz')):
            index = batch_index(p, self.spec)
            try:
                read_part(p, self.spec, index)
            except PartProblem as exc:
                if not exc.damaged:
                    if self._rewritten:   # not this study's folder: leave it as it was
                        self._rewritten.unlink(missing_ok=True)
                        self.notes.clear()
                    raise StudyError(f'--resume: {exc}; remove {self.dir} to start '
                                     'again') from None
                p.unlink(missing_ok=True)
                self.notes.append(f'{exc}: removed, its runs are run again')
                continue
            out.add(index)
        return out

    def save(self, index: int, columns: dict) -> None:
        """Write one finished batch, whole or not at all (OSError: nothing half-written)."""
        tmp = self.dir / f'.batch_{index:06d}.{os.getpid()}.tmp.npz'
        try:
            stamped: dict = {**columns, PART_DIGEST: np.array(digest(self.spec.to_dict()))}
            with open(tmp, 'wb') as fh:
                np.savez(fh, **stamped)
                fh.flush()
                os.fsync(fh.fileno())   # on disk before its name says it is there
            os.replace(tmp, self.path(index))
        finally:
            tmp.unlink(missing_ok=True)

    def columns(self) -> dict:
        """Join every batch in run order, each checked whole (StudyError naming a bad one)."""
        loaded = []
        for index in range(self.spec.batches):
            try:
                loaded.append(read_part(self.path(index), self.spec, index))
            except PartProblem as exc:
                raise StudyError(f'{exc}: run the same command with --resume to redo '
                                 'it') from None
        return {k: np.concatenate([b[k] for b in loaded]) for k in loaded[0]}

    def finish(self) -> dict:
        """
        Join the batches into the output table, remove the parts; return the columns.

        Where the table cannot be written (OSError), the parts stay for a --resume.
        """
        cols = self.columns()
        write_table(self.out, cols, metadata(self.spec))
        shutil.rmtree(self.dir, ignore_errors=True)
        return cols


def batch_index(path: Path, spec: StudySpec) -> int:
    """Return the batch index a part's name says (StudyError: a file of no batch of spec)."""
    digits = path.stem.split('_', 1)[1]
    if not digits.isdigit() or not int(digits) < spec.batches:
        raise StudyError(f'--resume: {path} is no batch of this study (batches 0 to '
                         f'{spec.batches - 1}); remove it')
    return int(digits)


def parts_study(folder: Path) -> dict:
    """Return the study an unfinished study's folder defines (its study.json), or say why not."""
    begun = folder / 'study.json'
    try:
        d = json.loads(begun.read_text())
    except FileNotFoundError:
        raise StudyError(f'{folder} holds no study.json (the definition of its parts): its '
                         'parts cannot be told apart; remove the folder to start '
                         'again') from None
    except OSError as exc:
        raise StudyError(f'{begun}: {exc.strerror or exc}') from None
    except ValueError as exc:
        raise StudyError(f'{begun}: not JSON ({exc}); remove {folder} to start again') from None
    if not isinstance(d, dict):
        raise StudyError(f'{begun}: not a study definition (a JSON object)')
    return d


def sidecar(path: Path) -> Path:
    """Return where a CSV table's metadata lives: ``NAME.csv-metadata.json`` beside it."""
    path = Path(path)
    return path.with_name(path.name + '-metadata.json')


def write_table(path: Path, cols: dict, meta: dict) -> None:
    """
    Write the study's table, whole or not at all (temporary files beside it, renamed).

    A CSV table's metadata goes to its :func:`sidecar`, renamed into place before the table.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + '.tmp')
    side = sidecar(path)
    side_tmp = side.with_name(side.name + '.tmp')
    try:
        if path.suffix == '.parquet':
            import pyarrow as pa
            import pyarrow.parquet as pq
            t = pa.table(cols).replace_schema_metadata(meta)
            pq.write_table(t, tmp)
        else:
            names = list(cols)
            side_tmp.write_text(strict_json.dumps(_csv_description(path, cols, meta), indent=1))
            with open(tmp, 'w', newline='') as fh:
                fh.write(','.join(names) + '\n')
                rows = zip(*(_csv_text(cols[n]) for n in names))
                fh.writelines(','.join(r) + '\n' for r in rows)
            os.replace(side_tmp, side)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
        side_tmp.unlink(missing_ok=True)


def _csv_description(path: Path, cols: dict, meta: dict) -> dict:
    """Describe a CSV table for its sidecar: CSV on the Web's skeleton, the study's metadata."""
    kinds = {'b': 'boolean', 'i': 'integer', 'u': 'integer'}
    columns = [{'name': n, 'datatype': kinds.get(np.asarray(v).dtype.kind, 'double')}
               for n, v in cols.items()]
    readable = {k: json.loads(v) if k in JSON_KEYS else v for k, v in meta.items()}
    return {'@context': 'http://www.w3.org/ns/csvw', 'url': path.name,
            'tableSchema': {'columns': columns}, **readable}


def _csv_text(values: np.ndarray) -> list:
    if values.dtype == bool:
        return ['true' if v else 'false' for v in values]
    if values.dtype.kind in 'iu':
        return [str(int(v)) for v in values]
    # the shortest text that reads back bit for bit; NaN (no value) as an empty cell
    return ['' if v != v else repr(float(v)) for v in values]


def read_table(path: Path | str) -> tuple:
    """Return (columns, metadata) of a study's table (Parquet or CSV)."""
    path = Path(path)
    if path.suffix == '.parquet':
        import pyarrow.parquet as pq
        t = pq.read_table(path)
        meta = {k.decode(): v.decode() for k, v in (t.schema.metadata or {}).items()}
        return {n: t.column(n).to_numpy() for n in t.column_names}, meta
    meta, lines = _csv_metadata(path), path.read_text().splitlines()
    while lines and lines[0].startswith('# '):   # a table of an earlier version: # lines
        k, _, v = lines.pop(0)[2:].partition(': ')
        meta[k] = v
    if not lines:
        raise StudyError(f'{path} is empty (no header row, no runs)')
    names = lines[0].split(',')
    cells = [ln.split(',') for ln in lines[1:]]
    for i, row in enumerate(cells):
        if len(row) != len(names):
            raise StudyError(f'{path} line {i + 2}: {len(row)} cells, the header has '
                             f'{len(names)}')
    return {n: _csv_column(path, n, [r[j] for r in cells]) for j, n in enumerate(names)}, meta


def _csv_column(path: Path, name: str, col: list) -> np.ndarray:
    """One column of a CSV table as numbers (an empty cell: NaN), or say which cell is not."""
    if any(c in ('true', 'false') for c in col):   # a boolean column: no cell else
        for i, c in enumerate(col):
            if c not in ('true', 'false'):   # 'maybe' or '' was read as false
                raise StudyError(f'{path} line {i + 2}: {name} is not true or false: {c!r}')
        return np.array([c == 'true' for c in col])
    try:
        if name == 'run':
            return np.array(col, dtype=np.int64)
        return np.array([c if c else 'nan' for c in col], dtype=float)
    except ValueError:
        kind = int if name == 'run' else float
        for i, c in enumerate(col):
            try:
                kind(c or 'nan')
            except ValueError:
                raise StudyError(f'{path} line {i + 2}: {name} is not a number: {c!r}') from None
        raise


def _csv_metadata(path: Path) -> dict:
    """Read a CSV table's metadata from its sidecar, as a Parquet schema holds it (as text)."""
    side = sidecar(path)
    if not side.exists():
        return {}
    try:
        d = json.loads(side.read_text())
    except ValueError as exc:
        raise StudyError(f'{side}: not JSON ({exc})') from None
    if not isinstance(d, dict):
        raise StudyError(f'{side}: not a table description (a JSON object)')
    return {k: strict_json.dumps(v) if k in JSON_KEYS else v for k, v in d.items()
            if k.startswith('shimmy_')}


def stored_study(out: Path) -> dict | None:
    """
    Return the study definition of ``out``: its unfinished parts', or its finished table's.

    None where neither is there (``to_dict``'s mapping otherwise, which from_dict reads); a
    StudyError saying what is wrong where one is there but its study cannot be read.
    """
    out = Path(out)
    folder = out.with_name(out.name + '.parts')
    if folder.exists():
        return parts_study(folder)
    if not out.exists():
        return None
    try:
        meta = read_table(out)[1]
    except OSError as exc:
        raise StudyError(f'{out}: {exc.strerror or exc}') from None
    except StudyError:   # says what is wrong already
        raise
    except (ValueError, IndexError, KeyError) as exc:
        raise StudyError(f'{out}: not a study table ({exc})') from None
    if 'shimmy_study' not in meta:
        where = f'no {sidecar(out)} beside it' if out.suffix == '.csv' else \
            'no shimmy_study in its metadata'
        raise StudyError(f'{out} has no study definition ({where}): which study it is '
                         'cannot be told')
    try:
        d = json.loads(meta['shimmy_study'])
    except ValueError as exc:
        raise StudyError(f"{out}: its metadata's shimmy_study is not JSON ({exc})") from None
    if not isinstance(d, dict):
        raise StudyError(f"{out}: its metadata's shimmy_study is not a study definition")
    return d
