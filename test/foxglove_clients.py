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
Foxglove WebSocket clients that are not ours, for the tests of the bridge and the replay.

:class:`Client` runs ``foxglove_client.js``: @foxglove/ws-protocol (npm) in a Node script,
with @foxglove/rosmsg to parse the advertised schemas and @foxglove/rosmsg2-serialization to
decode the CDR, as Foxglove itself does. :func:`install_npm_client` puts those packages in a
folder. :class:`SlowClient` is a bare WebSocket that subscribes and then reads nothing.
"""
import base64
import json
import os
from pathlib import Path
import shutil
import socket
import struct
import subprocess
import threading
import time

import numpy as np
from shimmy_ros.wire.cdr import header_stamp_ns

CLIENT = Path(__file__).resolve().parent / 'foxglove_client.js'
NPM_PACKAGES = ['@foxglove/ws-protocol@0.8', 'ws@8', '@foxglove/rosmsg@5',
                '@foxglove/rosmsg2-serialization@3']


def install_npm_client(top: Path):
    """
    Install the client's npm packages under ``top``; (node_modules, None) or (None, why not).

    Without node, npm or the npm registry the Foxglove tests skip with that reason.
    """
    node, npm = shutil.which('node'), shutil.which('npm')
    if node is None or npm is None:
        return None, 'node and npm are needed for the Foxglove client tests (not found)'
    try:
        r = subprocess.run([npm, 'install', '--silent', '--no-audit', '--no-fund',
                            '--prefix', str(top)] + NPM_PACKAGES,
                           capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        return None, 'npm install of the Foxglove client timed out (no registry here?)'
    if r.returncode != 0:
        return None, f'npm install of the Foxglove client failed: {r.stderr.strip()[-300:]}'
    return top / 'node_modules', None


class Client:
    """The npm Foxglove client running a plan; its events, as they come."""

    def __init__(self, node_modules, url, plan):
        env = dict(os.environ, NODE_PATH=str(node_modules))
        self.proc = subprocess.Popen(['node', str(CLIENT), url, json.dumps(plan)], env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.events = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.events.append(json.loads(line))

    def wait(self, timeout=60):
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise AssertionError(f'the Foxglove client did not finish in {timeout} s')
        self.reader.join(5)
        assert self.proc.returncode == 0, self.proc.stderr.read()
        return self

    def of(self, ev, **match):
        return [e for e in self.events if e['ev'] == ev and
                all(e.get(k) == v for k, v in match.items())]

    def messages(self, topic):
        return [e for e in self.events if e['ev'] == 'message' and e['topic'] == topic]

    def first(self, ev, timeout=30.0, **match):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            found = self.of(ev, **match)
            if found:
                return found[0]
            time.sleep(0.02)
        raise AssertionError(f'no {ev} {match} from the client in {timeout} s: '
                             f'{[e for e in self.events if e["ev"] != "message"][-5:]}')


def run_client(node_modules, url, plan, timeout=60):
    return Client(node_modules, url, plan).wait(timeout)


class SlowClient:
    """
    A WebSocket client that subscribes and then reads nothing, with a 4 KiB receive buffer.

    (Written here, not with the npm client: Node cannot make its socket's buffer small, and
    loopback's default buffers hold a minute of the rig's messages.)
    """

    def __init__(self, url, topics):
        host, port = url.split('//')[1].split(':')
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        self.sock.connect((host, int(port)))
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f'GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n'
                           f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                           'Sec-WebSocket-Version: 13\r\n'
                           'Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n').encode())
        self.buf = b''
        while b'\r\n\r\n' not in self.buf:
            self.buf += self.sock.recv(4096)
        head, self.buf = self.buf.split(b'\r\n\r\n', 1)
        assert b' 101 ' in head.split(b'\r\n')[0], head
        channels = {}
        while not all(t in channels for t in topics):
            op, payload = self.frame()
            if op == 1:
                msg = json.loads(payload)
                if msg.get('op') == 'advertise':
                    channels.update({c['topic']: c['id'] for c in msg['channels']})
        self.send_text(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': i + 1, 'channelId': channels[t]} for i, t in enumerate(topics)]}))

    def _read(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise EOFError('closed by the server')
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def frame(self):
        b0, b1 = self._read(2)
        n = b1 & 0x7f
        if n == 126:
            n = struct.unpack('>H', self._read(2))[0]
        elif n == 127:
            n = struct.unpack('>Q', self._read(8))[0]
        return b0 & 0x0f, self._read(n)

    def send_text(self, text):
        data = text.encode()
        mask = os.urandom(4)
        head = bytes([0x81]) + (bytes([0x80 | len(data)]) if len(data) < 126 else
                                bytes([0x80 | 126]) + struct.pack('>H', len(data)))
        self.sock.sendall(head + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(data)))

    def stamps_for(self, seconds):
        """Read for a while now: the stamps [ns] of the joint states that still come."""
        self.sock.settimeout(0.2)
        stamps, end = [], time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                op, payload = self.frame()
            except (TimeoutError, OSError, EOFError):
                continue
            # message data: op, subscription id, time, CDR; subscription 1 is joint_states
            if op == 2 and payload[0] == 1 and payload[1:5] == b'\x01\x00\x00\x00':
                stamps.append(header_stamp_ns(payload[13:]))
        return np.array(stamps)
