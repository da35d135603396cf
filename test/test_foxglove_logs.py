"""The foxglove-sdk's log records through :mod:`adaptive_control.foxglove.logs`: one per drop.

The end-to-end test runs the real SDK server (no ROS) with a client that subscribes, lets
data queue up and vanishes with a TCP reset: without the filter the server logs one error per
message still queued for it ("Broken pipe"); with it, one line for the drop.
"""
from __future__ import annotations

import base64
import json
import logging
import os
import re
import socket
import struct
import threading
import time

from adaptive_control.foxglove import logs

SUBPROTOCOL = 'foxglove.sdk.v1'


def _record(msg: str, level=logging.ERROR, name='foxglove.websocket.connected_client.poller'):
    return logging.LogRecord(name, level, __file__, 1, msg, None, None)


def test_once_per_client_connection():
    f = logs.OncePerClient()
    a, b = '127.0.0.1:4001', '127.0.0.1:4002'
    seq = ([f'Error receiving from client {a}: IO error: Connection reset by peer (os error 104)']
           + [f'Error sending message to client {a}: IO error: Broken pipe (os error 32)'] * 50
           + [f'Error sending message to client {b}: IO error: Broken pipe (os error 32)'] * 3)
    passed = [r for r in map(_record, seq) if f.filter(r)]
    assert [r.getMessage() for r in passed] == [seq[0] + logs.ONCE_NOTE, seq[51] + logs.ONCE_NOTE]
    assert f.suppressed == 52
    # other records pass untouched; a new connection at the same address is reported again
    other = _record('outbox for client 127.0.0.1:4001 full', logging.INFO)
    assert f.filter(other) and other.getMessage() == 'outbox for client 127.0.0.1:4001 full'
    assert f.filter(_record(f'Registered client {a}', logging.INFO))
    assert f.filter(_record(seq[1]))
    assert not f.filter(_record(seq[1]))
    # a record with %-arguments is matched on its formatted text
    r = logging.LogRecord('foxglove', logging.ERROR, __file__, 1,
                          'Error sending message to client %s: %s', (b, 'x'), None)
    assert not f.filter(r)


def test_forward_handler_levels_and_routing():
    got = []
    logger_name = 'foxglove_test_routing'
    once = logs.route_sdk_logs(lambda level, text: got.append((level, text)), logger_name)
    log = logging.getLogger(logger_name + '.websocket.server')
    log.info('Registered client 1.2.3.4:5')              # seen by the filter, not forwarded
    log.warning('a warning')
    for _ in range(3):
        log.error('Error sending message to client 1.2.3.4:5: IO error: Broken pipe')
    assert got == [(logging.WARNING, f'{log.name}: a warning'),
                   (logging.ERROR, f'{log.name}: Error sending message to client 1.2.3.4:5: '
                                   'IO error: Broken pipe' + logs.ONCE_NOTE)]
    assert once.suppressed == 2
    # routing again replaces the handler (no doubled lines)
    got.clear()
    logs.route_sdk_logs(lambda level, text: got.append(text), logger_name)
    log.warning('again')
    assert got == [f'{log.name}: again']
    assert not logging.getLogger(logger_name).propagate


def _raw_subscriber(port: int, channel_id: int) -> socket.socket:
    sock = socket.create_connection(('127.0.0.1', port), timeout=10)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                  f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                  f'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {SUBPROTOCOL}'
                  '\r\n\r\n').encode())
    head = b''
    while b'\r\n\r\n' not in head:
        head += sock.recv(1)
    assert b' 101 ' in head.split(b'\r\n')[0], head
    payload = json.dumps({'op': 'subscribe', 'subscriptions': [
        {'id': 1, 'channelId': channel_id}]}).encode()
    mask = os.urandom(4)
    sock.sendall(bytes([0x81, 0x80 | len(payload)]) + mask
                 + bytes(c ^ mask[i % 4] for i, c in enumerate(payload)))
    return sock


def _drop(sock: socket.socket) -> None:
    """Close with a TCP reset and no close frame (a killed viewer)."""
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack('ii', 1, 0))
    sock.close()


def test_a_dropped_client_with_queued_data_is_one_line():
    """The real SDK server: a client that stops reading and vanishes gives one error line."""
    import foxglove

    got: list[str] = []
    lock = threading.Lock()

    def log(level, text):
        with lock:
            got.append(text)
    logs.route_sdk_logs(log)
    ctx = foxglove.Context()
    server = foxglove.start_server(name='t', host='127.0.0.1', port=0, context=ctx,
                                   message_backlog_size=64)
    stop = threading.Event()
    try:
        channel = foxglove.Channel('/data', message_encoding='json', context=ctx,
                                   schema=foxglove.Schema(name='d', encoding='jsonschema',
                                                          data=b'{}'))
        clients = [_raw_subscriber(server.port, channel.id()) for _ in range(2)]
        data = json.dumps({'x': 'y' * 2000}).encode()

        def pump():
            while not stop.is_set():
                channel.log(data)
                time.sleep(0.0005)
        thread = threading.Thread(target=pump, daemon=True)
        thread.start()
        time.sleep(1.5)                 # never read: the kernel buffers and the outbox fill
        for sock in clients:
            _drop(sock)
        time.sleep(1.5)                 # the server's sender runs into the closed sockets
        stop.set()
        thread.join(5)
    finally:
        stop.set()
        server.stop()
    errors = [t for t in got if logs.CLIENT_ERROR.search(t)]
    per_client: dict[str, int] = {}
    for t in errors:
        addr = logs.CLIENT_ERROR.search(t).group(1)
        per_client[addr] = per_client.get(addr, 0) + 1
    assert len(per_client) == 2 and set(per_client.values()) == {1}, (per_client, got)
    assert all(t.endswith(logs.ONCE_NOTE) for t in errors)
    assert not [t for t in got if re.search(r'Broken pipe', t) and not
                t.endswith(logs.ONCE_NOTE)], got
