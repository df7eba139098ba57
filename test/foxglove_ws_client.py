"""A minimal WebSocket client (RFC 6455 over a plain socket) speaking the Foxglove WebSocket protocol,
for tests: handshake with a subprotocol, JSON text ops, binary message data, clean close. Every wait
polls against a deadline; nothing sleeps."""
from __future__ import annotations

import base64
import hashlib
import json
import os
import socket
import struct
import time

GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"
TEXT, BINARY, CLOSE, PING, PONG = 0x1, 0x2, 0x8, 0x9, 0xA
MESSAGE_DATA, TIME = 0x01, 0x02            # server binary opcodes


class WsClient:
    def __init__(self, host: str, port: int, subprotocol: str, timeout: float = 10.0):
        self.sock = socket.create_connection((host, port), timeout=timeout)
        self.buf = b""
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                           f"Sec-WebSocket-Protocol: {subprotocol}\r\n\r\n").encode())
        deadline = time.monotonic() + timeout
        while b"\r\n\r\n" not in self.buf:
            self._fill(deadline)
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        lines = head.decode("latin-1").split("\r\n")
        if " 101 " not in lines[0] + " ":
            raise ConnectionError(f"handshake refused: {head!r}")
        headers = {k.strip().lower(): v.strip() for k, v in (line.split(":", 1) for line in lines[1:] if ":" in line)}
        accept = base64.b64encode(hashlib.sha1((key + GUID).encode()).digest()).decode()
        if headers.get("sec-websocket-accept") != accept:
            raise ConnectionError("bad Sec-WebSocket-Accept")
        self.subprotocol = headers.get("sec-websocket-protocol")
        self.closed = False

    def _fill(self, deadline: float) -> None:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise TimeoutError("no data from the server before the deadline")
        self.sock.settimeout(remaining)
        chunk = self.sock.recv(65536)
        if not chunk:
            raise ConnectionError("server closed the connection")
        self.buf += chunk

    def _need(self, n: int, deadline: float) -> None:
        while len(self.buf) < n:
            self._fill(deadline)

    def _frame(self, deadline: float) -> tuple[bool, int, bytes]:
        """One whole frame; the buffer is consumed only once the frame is complete, so a deadline
        passing mid-frame loses nothing."""
        self._need(2, deadline)
        b0, b1 = self.buf[0], self.buf[1]
        n, pos = b1 & 0x7F, 2
        if n == 126:
            self._need(pos + 2, deadline)
            (n,) = struct.unpack_from(">H", self.buf, pos)
            pos += 2
        elif n == 127:
            self._need(pos + 8, deadline)
            (n,) = struct.unpack_from(">Q", self.buf, pos)
            pos += 8
        mask = None
        if b1 & 0x80:
            self._need(pos + 4, deadline)
            mask, pos = self.buf[pos:pos + 4], pos + 4
        self._need(pos + n, deadline)
        payload, self.buf = self.buf[pos:pos + n], self.buf[pos + n:]
        if mask:
            payload = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        return bool(b0 & 0x80), b0 & 0x0F, payload

    def recv(self, deadline: float) -> tuple[int, bytes]:
        """The next data message (opcode, payload); answers pings, reassembles fragments."""
        parts, opcode = [], None
        while True:
            fin, op, payload = self._frame(deadline)
            if op == PING:
                self._send(PONG, payload)
                continue
            if op == CLOSE:
                self.closed = True
                return CLOSE, payload
            if op != 0:
                opcode = op
            parts.append(payload)
            if fin:
                return opcode, b"".join(parts)

    def _send(self, opcode: int, payload: bytes) -> None:
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x80 | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def send_json(self, body: dict) -> None:
        self._send(TEXT, json.dumps(body).encode())

    def close(self, timeout: float = 5.0) -> bool:
        """Close handshake: send close 1000, then wait for the server's close frame or its orderly end
        of the TCP stream (foxglove-sdk's server ends the stream without echoing the frame). True
        when either came before the deadline."""
        deadline = time.monotonic() + timeout
        ok = self.closed
        try:
            if not self.closed:
                self._send(CLOSE, struct.pack(">H", 1000))
                while True:
                    op, _ = self.recv(deadline)
                    if op == CLOSE:
                        ok = True
                        break
        except ConnectionError as error:
            ok = "closed the connection" in str(error)       # EOF, not a reset
        except (TimeoutError, OSError):
            ok = False
        finally:
            self.closed = True
            self.sock.close()
        return ok


def parse_message_data(payload: bytes) -> tuple[int, int, bytes]:
    """(subscription id, log time ns, message bytes) of a MessageData frame."""
    if payload[0] != MESSAGE_DATA:
        raise ValueError(f"not MessageData: opcode {payload[0]}")
    sub_id, log_time = struct.unpack_from("<IQ", payload, 1)
    return sub_id, log_time, payload[13:]
