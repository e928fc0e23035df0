"""A minimal LSP client over stdio: Content-Length framed JSON-RPC, as editors speak it."""

import json
import subprocess
import sys
import time


class Client:
    def __init__(self):
        self.proc = subprocess.Popen([sys.executable, "-m", "rbcnc.cli", "lsp"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.next_id = 0
        self.notifications = []

    def _send(self, message):
        body = json.dumps(message).encode()
        self.proc.stdin.write(b"Content-Length: %d\r\n\r\n" % len(body) + body)
        self.proc.stdin.flush()

    def _read(self):
        headers = {}
        while True:
            line = self.proc.stdout.readline()
            if not line:
                raise EOFError(self.proc.stderr.read().decode())
            line = line.strip()
            if not line:
                break
            key, value = line.decode().split(":", 1)
            headers[key.lower()] = value.strip()
        return json.loads(self.proc.stdout.read(int(headers["content-length"])))

    def answer(self, method, params):
        """The whole response to a request: its result, or its error."""
        self.next_id += 1
        wanted = self.next_id
        self._send({"jsonrpc": "2.0", "id": wanted, "method": method, "params": params})
        while True:
            message = self._read()
            if message.get("id") == wanted and "method" not in message:
                return message
            if "method" in message and "id" not in message:
                self.notifications.append(message)

    def request(self, method, params):
        return self.answer(method, params).get("result")

    def notify(self, method, params):
        self._send({"jsonrpc": "2.0", "method": method, "params": params})

    def diagnostics(self, uri, version=None, timeout=10.0):
        """Wait for the next publishDiagnostics of ``uri`` (of ``version``, when given)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for index, message in enumerate(self.notifications):
                params = message.get("params", {})
                if message["method"] == "textDocument/publishDiagnostics" and params.get("uri") == uri and (
                        version is None or params.get("version") == version):
                    del self.notifications[: index + 1]
                    return params["diagnostics"]
            self.notifications.append(self._read())
        raise TimeoutError(uri)

    def start(self, root):
        self.request("initialize", {"processId": None, "rootUri": f"file://{root}", "capabilities": {}})
        self.notify("initialized", {})
        return self

    def open(self, uri, text, version=1):
        self.notify("textDocument/didOpen", {"textDocument": {"uri": uri, "languageId": "rbp", "version": version,
                                                              "text": text}})

    def change(self, uri, text, version):
        self.notify("textDocument/didChange", {"textDocument": {"uri": uri, "version": version},
                                               "contentChanges": [{"text": text}]})

    def stop(self):
        try:
            self.request("shutdown", None)
            self.notify("exit", None)
            self.proc.wait(5)
        except Exception:
            self.proc.kill()
