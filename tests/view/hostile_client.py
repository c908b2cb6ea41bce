#!/usr/bin/env python3
"""Misbehaves at formation_view as a stranger on the network might, with raw
sockets (standard library only, so that it can also refuse to read), and
records what the view answered: bad JSON, a message without op, an unknown op,
an op of a capability it does not offer, subscriptions to a channel that does
not exist and with a bad id, a binary message, a 100 MB frame, a client that
subscribes to everything and never reads; then checks that a fresh client is
still served. Usage: hostile_client.py HOST PORT OUT.json"""
import base64, json, os, socket, struct, sys, time

host, port, out_path = sys.argv[1], int(sys.argv[2]), sys.argv[3]
SUB = "foxglove.websocket.v1"


def connect(rcvbuf=None):
    s = socket.socket()
    if rcvbuf:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)  # before connect: the window it offers
    s.settimeout(10)
    s.connect((host, port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {SUB}\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = s.recv(1)
        if not chunk:
            raise RuntimeError("closed during the handshake")
        head += chunk
    if not head.startswith(b"HTTP/1.1 101"):
        raise RuntimeError("handshake refused: " + head.decode(errors="replace").splitlines()[0])
    return s


def frame(payload, opcode=1):
    """A masked client frame (RFC 6455 5.2)."""
    n = len(payload)
    head = bytes([0x80 | opcode])
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 65536:
        head += bytes([0x80 | 126]) + struct.pack(">H", n)
    else:
        head += bytes([0x80 | 127]) + struct.pack(">Q", n)
    mask = os.urandom(4)
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def read_exact(s, n):
    data = b""
    while len(data) < n:
        chunk = s.recv(n - len(data))
        if not chunk:
            raise EOFError
        data += chunk
    return data


def read_frame(s):
    """(opcode, payload) of one server frame (unmasked)."""
    b0, b1 = read_exact(s, 2)
    n = b1 & 0x7F
    if n == 126:
        n = struct.unpack(">H", read_exact(s, 2))[0]
    elif n == 127:
        n = struct.unpack(">Q", read_exact(s, 8))[0]
    return b0 & 0x0F, read_exact(s, n)


def texts_for(s, seconds):
    """The JSON text messages the server sends within `seconds` (binary ones skipped)."""
    end, texts = time.time() + seconds, []
    while time.time() < end:
        s.settimeout(max(0.05, end - time.time()))
        try:
            op, payload = read_frame(s)
        except (socket.timeout, TimeoutError):
            break
        if op == 1:
            texts.append(json.loads(payload))
        elif op == 8:
            texts.append({"op": "<close>", "code": struct.unpack(">H", payload[:2])[0] if payload else None})
            break
    return texts


def closed_within(s, seconds):
    """How the server ended the connection within `seconds`, reading everything: None if it did not."""
    end = time.time() + seconds
    while time.time() < end:
        s.settimeout(max(0.05, end - time.time()))
        try:
            op, payload = read_frame(s)
        except (socket.timeout, TimeoutError):
            return None
        except (EOFError, ConnectionResetError) as e:
            return {"how": "connection ended" if isinstance(e, EOFError) else "connection reset"}
        if op == 8:
            return {"how": "close frame", "code": struct.unpack(">H", payload[:2])[0] if payload else None,
                    "reason": payload[2:].decode(errors="replace")}
    return None


out = {}
# 1. Malformed and unoffered messages: an error status for each, the connection stays.
a = connect()
greeting = texts_for(a, 1.0)
channels = next(t for t in greeting if t.get("op") == "advertise")["channels"]
for m in ["{not json", json.dumps({"hello": 1}), json.dumps({"op": "selfDestruct"}),
          json.dumps({"op": "getParameters", "parameterNames": []}),
          json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 999}]}),
          json.dumps({"op": "subscribe", "subscriptions": [{"id": "x", "channelId": channels[0]["id"]}]}),
          json.dumps({"op": "unsubscribe", "subscriptionIds": [42]}), "\xff\xfe not utf-8 either"]:
    a.sendall(frame(m.encode("utf-8", errors="surrogateescape") if isinstance(m, str) else m))
a.sendall(frame(b"\x01\x02\x03", opcode=2))
replies = texts_for(a, 1.5)
out["sent"] = 9
out["statuses"] = [t for t in replies if t.get("op") == "status"]
out["closed_after_bad_messages"] = any(t.get("op") == "<close>" for t in replies)
a.close()

# 2. A frame announcing 100 MB: the connection is closed (the view reads at most 64 KiB).
b = connect()
texts_for(b, 0.5)
big = 100 * 1024 * 1024
b.sendall(bytes([0x82, 0x80 | 127]) + struct.pack(">Q", big) + os.urandom(4))
try:
    b.sendall(b"\0" * (1 << 20))  # the start of its payload
except OSError:
    pass
out["big_frame"] = closed_within(b, 10)
b.close()

# 3. Subscribes to everything and never reads (a small receive window, as a
# stalled client's fills): the view closes it and carries on.
c = connect(rcvbuf=32 * 1024)
texts_for(c, 0.5)
c.sendall(frame(json.dumps({"op": "subscribe",
                            "subscriptions": [{"id": i + 1, "channelId": ch["id"]} for i, ch in enumerate(channels)]}).encode()))
t0 = time.time()
time.sleep(20)  # not reading
out["never_reads"] = closed_within(c, 15)
if out["never_reads"]:
    out["never_reads"]["after_s"] = round(time.time() - t0, 1)
c.close()

# 4. A fresh client is still served.
d = connect()
fresh = texts_for(d, 1.0)
out["fresh_served"] = any(t.get("op") == "serverInfo" for t in fresh) and any(t.get("op") == "advertise" for t in fresh)
d.close()
json.dump(out, open(out_path, "w"), indent=1)
print(json.dumps(out, indent=1))
