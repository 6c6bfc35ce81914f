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
Damaged, cut and wrong input files.

Every reading command answers with what is wrong, reads what is intact, and never shows a traceback
(exit 0 read in full, 1 damaged: the intact part was read, 2 unusable).
"""
import contextlib
import io
import os
import random
import re
import struct
import subprocess

import pytest
from shimmy_ros.cli.report import info_main
from shimmy_ros.cli.report import main as report_main
from shimmy_ros.recording.bag_reader import bag_info
from shimmy_ros.recording.salvage import MAGIC
from support import SHIMMY

COMMANDS = {'info': info_main, 'report': report_main}


@pytest.fixture(scope='module')
def good(tmp_path_factory):
    """Record 2 s of `shimmy rig`: a real recording (several chunks, flushed every 0.2 s)."""
    out = tmp_path_factory.mktemp('good') / 'run.mcap'
    r = subprocess.run(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=2', '-p',
                                 f'output:={out}', '-p', 'flush_period:=0.2'],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0 and out.exists(), r.stdout + r.stderr
    return out.read_bytes()


def _run(command, path):
    """(exit code, stdout, stderr) of a command called in-process; an exception fails."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = COMMANDS[command]([str(path)])
    return rc, out.getvalue(), err.getvalue()


def _records(data):
    """(offset, opcode, end) of each top-level record of an intact file."""
    pos, out = 8, []
    while pos < len(data) - 8:
        op, length = data[pos], struct.unpack_from('<Q', data, pos + 1)[0]
        out.append((pos, op, pos + 9 + length))
        pos += 9 + length
    return out


def _chunks(data):
    """(offset, end, messages, start ns, end ns) of each chunk, its count from its indexes."""
    out = []
    for pos, op, end in _records(data):
        if op == 0x06:   # chunk: message start and end time lead its content
            start_ns, end_ns = struct.unpack_from('<QQ', data, pos + 9)
            out.append([pos, end, 0, start_ns, end_ns])
        elif op == 0x07 and out:   # a message index of the chunk before: 16 bytes a message
            n = struct.unpack_from('<I', data, pos + 9 + 2)[0]
            out[-1][2] += n // 16
    return [tuple(c) for c in out]


def test_the_good_file_reads_clean(good, tmp_path):
    p = tmp_path / 'good.mcap'
    p.write_bytes(good)
    for command in COMMANDS:
        rc, out, err = _run(command, p)
        assert rc == 0 and err == '', (command, err)
    assert sum(op == 0x06 for _, op, _ in _records(good)) >= 5   # several chunks


@pytest.mark.parametrize('kind', ['empty', 'text', 'directory', 'missing', 'wrong magic',
                                  'magic only'])
def test_unusable_input_is_one_line_and_exit_2(good, tmp_path, kind):
    p = tmp_path / f'{kind.replace(" ", "_")}.mcap'
    if kind == 'empty':
        p.write_bytes(b'')
    elif kind == 'text':
        p.write_text('time,delta\n0,0.01\n')
    elif kind == 'directory':
        p.mkdir()
    elif kind == 'wrong magic':
        p.write_bytes(b'\x89MCAX0\r\n' + good[8:])
    elif kind == 'magic only':
        p.write_bytes(MAGIC)
    for command in ('info', 'report', 'replay'):
        r = subprocess.run(SHIMMY + [command, str(p)], capture_output=True, text=True,
                           timeout=60)
        lines = [ln for ln in r.stderr.splitlines() if str(p) in ln]
        assert r.returncode == 2, (command, kind, r.stdout, r.stderr)
        assert len(lines) == 1 and 'Traceback' not in r.stderr + r.stdout, (command, r.stderr)


def test_cut_anywhere_reads_the_intact_part_and_says_so(good, tmp_path):
    records = _records(good)
    chunks = _chunks(good)
    rng = random.Random(3)
    offsets = set()
    for _, _, end in records[:: max(1, len(records) // 20)]:   # record boundaries
        offsets.update({end, end + 1, end - 1})
    offsets.update(rng.randrange(9, len(good)) for _ in range(20))   # inside records
    full = bag_info(_write(tmp_path / 'full.mcap', good))['messages']
    data_end = next(pos for pos, op, _ in records if op == 0x0F)
    for cut in sorted(o for o in offsets if 9 <= o < len(good) - 1):
        p = _write(tmp_path / 'cut.mcap', good[:cut])
        for command in COMMANDS:
            rc, out, err = _run(command, p)
            if command == 'report' and rc == 2:   # cut before the first joint state
                assert 'no joint_states' in err or 'is cut short' in err, err
                continue
            # a cut inside a record is damage; at a record boundary of the data section the
            # file is only unfinished (as a killed writer leaves it)
            at_boundary = cut in {end for _, _, end in records} and cut <= data_end
            assert rc == (0 if at_boundary else 1), (cut, command, err)
            assert err and all(str(p) in line for line in err.splitlines()), (cut, err)
            if at_boundary:
                assert 'unfinished: the file ends at byte' in err and 'truncated' not in err, \
                    (cut, err)
            else:
                assert 'truncated' in err and 'unfinished' not in err, (cut, err)
        # every message of every chunk that ends before the cut, and none other
        expected = full if cut > data_end else \
            sum(n for _, end, n, _, _ in chunks if end <= cut)
        assert bag_info(p)['messages'] == expected, cut


def _write(path, data):
    path.write_bytes(data)
    return path


def test_a_few_hundred_byte_flips_are_all_named(good, tmp_path):
    rng = random.Random(11)
    p = tmp_path / 'flip.mcap'
    for trial in range(250):
        b = bytearray(good)
        i = rng.randrange(len(b))
        b[i] ^= 1 << rng.randrange(8)
        p.write_bytes(bytes(b))
        rc, out, err = _run('info', p)
        if i < 8:   # the magic itself
            assert rc == 2 and 'not an MCAP file' in err, (i, err)
            continue
        assert rc == 1, (i, out[-300:], err)   # never a silent 0: every byte is covered
        assert err and all(str(p) in ln for ln in err.splitlines()), (i, err)


def test_a_damaged_record_length_skips_to_the_next_chunk(good, tmp_path):
    records = _records(good)
    chunks = [(pos, end) for pos, op, end in records if op == 0x06]
    pos, _ = chunks[2]
    b = bytearray(good)
    struct.pack_into('<Q', b, pos + 1, 1 << 40)   # the third chunk's length: absurd
    p = _write(tmp_path / 'badlen.mcap', bytes(b))
    rc, out, err = _run('info', p)
    assert rc == 1 and 'bad record at byte' in err, err
    full, damaged = bag_info(_write(tmp_path / 'g.mcap', good)), bag_info(p)
    # only the damaged chunk is lost: the chunks after it are read again
    assert damaged['messages'] > full['messages'] * (1 - 2.0 / len(chunks)), \
        (damaged['messages'], full['messages'])


def test_a_corrupt_chunk_is_skipped_with_its_count_and_span(good, tmp_path):
    records = _records(good)
    chunks = [(pos, end) for pos, op, end in records if op == 0x06]
    pos, end = chunks[3]
    b = bytearray(good)
    b[(pos + end) // 2] ^= 0xFF   # inside the compressed data
    p = _write(tmp_path / 'chunk.mcap', bytes(b))
    _, _, n, start_ns, end_ns = _chunks(good)[3]
    # the reason is what the damaged bytes do: stop decompressing, or decompress to the wrong
    # size or the wrong CRC; the count and span come from the chunk's index and header
    said = (rf'chunk 4 of {len(chunks)} is corrupt \((zstd data does not decompress: .+|'
            rf'\d+ bytes decompressed, \d+ expected|CRC mismatch)\): skipped {n} messages, '
            rf'{(end_ns - start_ns) * 1e-9:.2f} s$')
    for command in COMMANDS:
        rc, out, err = _run(command, p)
        assert rc == 1 and re.search(said, err, re.M), (said, err)
    # the replay plays what is intact, and says the same
    r = subprocess.run(SHIMMY + ['replay', str(p), '--topics', '/tyre_force', '--delay', '0',
                                 '--rate', '20'], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and 'chunk 4 of' in r.stderr and 'Traceback' not in r.stderr, \
        r.stdout + r.stderr


@pytest.mark.skipif(os.geteuid() == 0, reason='root reads any file: no unreadable file here')
def test_an_unreadable_file_is_named(good, tmp_path):
    p = _write(tmp_path / 'locked.mcap', good)
    p.chmod(0)
    rc, out, err = _run('info', p)
    assert rc == 2 and 'permission denied' in err
