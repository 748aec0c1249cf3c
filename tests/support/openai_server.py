"""A real HTTP server on 127.0.0.1 speaking the OpenAI chat-completions protocol, with faults.

Used by the LLM tests and benches to drive litellm end to end without network access, and
runnable on its own (``python tests/support/openai_server.py --port 8000 --fail-share 0.3``)
as an independent OpenAI-compatible endpoint for trying avos by hand.

Each request gets a *fault* (None = a normal answer):

- ``malformed``: 200 with an answer no query can parse;
- ``500`` (or any other status code, e.g. ``401``, ``503``): an error answer with that status;
- ``429:S``: rate limited, with ``Retry-After: S`` (seconds);
- ``slow:S``: answers correctly, but only after S seconds (beyond the client's timeout);
- ``drop``: closes the connection without answering;
- ``badjson``: 200 whose body is not JSON.

Faults come from a queue (``faults``, consumed in order, one per request) or from a function
``fault_fn(index, body)``; answers come from ``responder(body) -> str``. Every request body
and its headers are recorded in ``requests``.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import random
import re
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Callable, Iterable, Optional

FAULTS = ("malformed", "500", "429", "slow", "drop", "badjson")
MALFORMED = "¯\\_(ツ)_/¯ I would rather not say."


@dataclass
class Recorded:
    path: str
    headers: dict[str, str]
    body: dict[str, Any]
    fault: Optional[str]
    t: float

    def text(self) -> str:
        """All text parts of the request's messages, joined."""
        out = []
        for m in self.body.get("messages", []):
            c = m.get("content")
            if isinstance(c, str):
                out.append(c)
            elif isinstance(c, list):
                out += [p.get("text", "") for p in c if p.get("type") == "text"]
        return "\n".join(out)

    def image_urls(self) -> list[str]:
        return [p["image_url"]["url"] for m in self.body.get("messages", []) if isinstance(m.get("content"), list)
                for p in m["content"] if p.get("type") == "image_url"]


def last_user_text(body: dict[str, Any]) -> str:
    """The text of the first user message (the rendered prompt)."""
    for m in body.get("messages", []):
        if m.get("role") != "user":
            continue
        c = m.get("content")
        if isinstance(c, str):
            return c
        return "\n".join(p.get("text", "") for p in c if p.get("type") == "text")
    return ""


def share_faults(share: float, seed: int = 0, kinds: Iterable[str] = ("malformed", "500", "429:1", "slow:30", "drop"),
                 ) -> Callable[[int, dict], Optional[str]]:
    """A fault for about `share` of the requests, cycling through `kinds`, decided by a seeded RNG per request index."""
    kinds = list(kinds)

    def fn(index: int, body: dict) -> Optional[str]:
        r = random.Random(f"{seed}:{index}")
        return kinds[r.randrange(len(kinds))] if r.random() < share else None

    return fn


def _h(text: str) -> int:
    return int(hashlib.sha256(text.encode()).hexdigest()[:8], 16)


def model_like_answer(body: dict[str, Any]) -> str:
    """A deterministic, model-like answer to avos' prompts (a function of the request content only).

    Recognises the prompts of conf/prompts/ (related semantics, attraction, target
    identification, planning) and the LLM tests' probe agent, and answers in the loose formats
    real models use (mixed case, extra words, JSON in prose); anything else gets "ok".
    """
    text = last_user_text(body)
    h = _h(json.dumps(body.get("messages", []), sort_keys=True))
    low = text.lower()
    if "separated by periods" in low or "list objects" in low:
        return ["Building. Car. Road. Tree.", "car. building. parking lot.", "1. building\n2. car\n3. road"][h % 3]
    if "for each of these objects:" in low:
        line = text.split("For each of these objects:", 1)[1].splitlines()[0]
        classes = [c.strip() for c in line.split(",") if c.strip()]
        scores = {c: round(((_h(c) % 90) + 5) / 100.0, 2) for c in classes}
        return "Here are the scores: " + json.dumps(scores)
    if '"identified"' in low and "planning" not in low and "feasible actions" not in low:
        return '{"identified": false, "confidence": 0.2, "candidate": -1}'
    if "feasible actions:" in low:
        feasible = [a.strip() for a in text.split("Feasible actions:", 1)[1].splitlines()[0].split(",") if a.strip()]
        moves = [a for a in feasible if a.lower() != "stop"]
        for marker in ("Exploitation advice: ", "there are places you have not checked yet; "):
            if marker in text:
                advised = text.split(marker, 1)[1].split(" ")[0:2]
                cand = " ".join(advised)
                if cand in moves and h % 4 != 0:
                    return [cand, f"I will {cand.lower()}.", f"**{cand.upper()}**"][h % 3]
        if not moves or h % 23 == 0:
            return "Stop"
        pick = moves[h % len(moves)]
        return [pick, f"Action: {pick.lower()}", f"{pick.upper()}."][h % 3]
    if "only return the name of the action" in low:
        m = re.search(r"Step (\d+)", text)
        step = int(m.group(1)) if m else 0
        seq = ["go forward", "Turn Left.", "I choose: Go Up", "GO FORWARD", "go right", "Turn right"]
        return "Stop" if step >= 5 else seq[step % len(seq)]
    return "ok"


class OpenAIServer:
    """``with OpenAIServer(responder) as srv: ... srv.base_url ... srv.count``"""

    def __init__(self, responder: Optional[Callable[[dict], str]] = None, latency_s: float = 0.0,
                 faults: Iterable[Optional[str]] = (), fault_fn: Optional[Callable[[int, dict], Optional[str]]] = None,
                 port: int = 0, host: str = "127.0.0.1"):
        self.responder = responder or (lambda body: "ok")
        self.latency_s = latency_s
        self.faults: deque = deque(faults)
        self.fault_fn = fault_fn
        self.requests: list[Recorded] = []
        self._lock = threading.Lock()
        self._closing = threading.Event()
        self._index = 0
        self._conns: set[socket.socket] = set()
        self._host, self._port = host, port
        self._httpd: Optional[ThreadingHTTPServer] = None
        self._thread: Optional[threading.Thread] = None

    # -- lifecycle --------------------------------------------------------------------------
    def start(self) -> "OpenAIServer":
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args: Any) -> None:
                pass

            def setup(self) -> None:
                super().setup()
                with server._lock:
                    server._conns.add(self.connection)

            def finish(self) -> None:
                with server._lock:
                    server._conns.discard(self.connection)
                super().finish()

            def do_GET(self) -> None:
                if self.path.rstrip("/").endswith("/models"):
                    self._json(200, {"object": "list", "data": [{"id": "test-model", "object": "model"}]})
                else:
                    self._json(404, {"error": {"message": "not found", "type": "invalid_request_error"}})

            def do_POST(self) -> None:
                n = int(self.headers.get("content-length") or 0)
                raw = self.rfile.read(n)
                try:
                    body = json.loads(raw)
                except json.JSONDecodeError:
                    self._json(400, {"error": {"message": "body is not JSON", "type": "invalid_request_error"}})
                    return
                server._handle(self, body)

            def _json(self, code: int, obj: Any, headers: Optional[dict] = None) -> None:
                data = json.dumps(obj).encode()
                self._raw(code, data, "application/json", headers)

            def _raw(self, code: int, data: bytes, ctype: str, headers: Optional[dict] = None) -> None:
                try:
                    self.send_response(code)
                    self.send_header("content-type", ctype)
                    self.send_header("content-length", str(len(data)))
                    for k, v in (headers or {}).items():
                        self.send_header(k, v)
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout) before the answer came

        self._httpd = ThreadingHTTPServer((self._host, self._port), Handler)
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._closing.set()
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._httpd = None
        with self._lock:
            conns = list(self._conns)
        for c in conns:  # keep-alive connections outlive serve_forever(): a stopped server must not answer
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def __enter__(self) -> "OpenAIServer":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    @property
    def port(self) -> int:
        assert self._httpd is not None, "start() first"
        return self._httpd.server_address[1]

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}/v1"

    @property
    def count(self) -> int:
        with self._lock:
            return len(self.requests)

    def reset(self) -> None:
        with self._lock:
            self.requests.clear()

    def fault_counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        with self._lock:
            for r in self.requests:
                k = (r.fault or "ok").split(":")[0]
                out[k] = out.get(k, 0) + 1
        return out

    # -- one request ------------------------------------------------------------------------
    def _next_fault(self, body: dict) -> Optional[str]:
        with self._lock:
            index = self._index
            self._index += 1
            if self.faults:
                return self.faults.popleft()
        return self.fault_fn(index, body) if self.fault_fn else None

    def _handle(self, h: Any, body: dict) -> None:
        fault = self._next_fault(body)
        headers = {k.lower(): v for k, v in h.headers.items()}
        with self._lock:
            self.requests.append(Recorded(h.path, headers, body, fault, time.monotonic()))
        if not h.path.rstrip("/").endswith("/chat/completions"):
            h._json(404, {"error": {"message": f"no route {h.path}", "type": "invalid_request_error"}})
            return
        kind, _, arg = (fault or "").partition(":")
        if self.latency_s:
            self._closing.wait(self.latency_s)
        if kind == "drop":
            h.close_connection = True
            try:
                h.connection.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            return
        if kind.isdigit() and kind != "429":
            h._json(int(kind), {"error": {"message": f"scripted status {kind}", "type": "server_error"}})
            return
        if kind == "429":
            h._json(429, {"error": {"message": "rate limited (scripted)", "type": "rate_limit_error"}},
                    {"retry-after": arg or "1"})
            return
        if kind == "slow":
            self._closing.wait(float(arg or 30))
        if kind == "badjson":
            h._raw(200, b"{\"id\": \"cut", "application/json")
            return
        answer = MALFORMED if kind == "malformed" else str(self.responder(body))
        h._json(200, completion(body, answer))


def completion(body: dict, answer: str) -> dict[str, Any]:
    """A chat.completion object; token counts are a deterministic function of the request."""
    rec = Recorded("", {}, body, None, 0.0)
    prompt_tokens = max(1, len(rec.text()) // 4) + 85 * len(rec.image_urls())
    completion_tokens = max(1, len(answer.split()))
    digest = hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:12]
    return {
        "id": f"chatcmpl-{digest}", "object": "chat.completion", "created": 1700000000,
        "model": body.get("model", "test-model"),
        "choices": [{"index": 0, "message": {"role": "assistant", "content": answer}, "finish_reason": "stop"}],
        "usage": {"prompt_tokens": prompt_tokens, "completion_tokens": completion_tokens,
                  "total_tokens": prompt_tokens + completion_tokens},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description="An OpenAI-compatible loopback server with scripted faults.")
    ap.add_argument("--port", type=int, default=8000)
    ap.add_argument("--latency", type=float, default=0.0, help="seconds added to every answer")
    ap.add_argument("--fail-share", type=float, default=0.0, help="share of requests that get a fault")
    ap.add_argument("--faults", default="malformed,500,429:1,slow:30,drop", help="fault kinds to cycle through")
    ap.add_argument("--answer", default="", help="the answer to every request (default: model_like_answer)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    srv = OpenAIServer((lambda body: args.answer) if args.answer else model_like_answer, args.latency, port=args.port,
                       fault_fn=share_faults(args.fail_share, args.seed, args.faults.split(",")) if args.fail_share else None)
    srv.start()
    print(f"listening on {srv.base_url} (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(5)
            print(f"requests: {srv.count} {srv.fault_counts()}", flush=True)
    except KeyboardInterrupt:
        srv.stop()


if __name__ == "__main__":
    main()
