"""dolsimd as a child process of a Python test: loopback ports 0, a fresh database in `workdir`.

Shared by the Python client's end-to-end and auth tests and the browser test. The server prints
`dolsimd listening grpc=ADDR http=ADDR` on stdout once it listens; `grpc` and `http` are those
addresses. Only the process started here is ever signalled.
"""

import os
import re
import signal
import subprocess
import unittest


class Dolsimd:
    """Starts $DOLSIM_DOLSIMD with --db WORKDIR/DB_NAME and the given extra arguments.

    required: a missing binary fails the test (AssertionError) instead of skipping it, for tests
    that CI must never skip. cwd: the server's working directory (default: the test's).
    """

    def __init__(self, workdir, *extra, db_name="dolsim.db", workers=2, http=True,
                 required=False, cwd=None):
        binary = os.environ.get("DOLSIM_DOLSIMD", "")
        if not binary or not os.access(binary, os.X_OK):
            message = f"DOLSIM_DOLSIMD={binary!r} is not an executable"
            if required:
                raise AssertionError(message)
            raise unittest.SkipTest(message)
        self.log = open(os.path.join(workdir, "dolsimd.log"), "w+")
        self.proc = subprocess.Popen(
            [binary, "--db", os.path.join(workdir, db_name), "--grpc-listen", "127.0.0.1:0",
             "--http-listen", "127.0.0.1:0" if http else "", "--workers", str(workers), *extra],
            cwd=cwd, stdout=subprocess.PIPE, stderr=self.log, text=True)
        line = self.proc.stdout.readline()  # blocks until it listens (or exits)
        m = re.match(r"dolsimd listening grpc=(\S+) http=(\S+)", line)
        if not m:
            self.stop()
            raise AssertionError(f"dolsimd did not start: {line!r}\n{self.log_text()}")
        self.grpc, self.http = m.group(1), m.group(2)

    def log_text(self):
        if self.log.closed:
            with open(self.log.name) as f:
                return f.read()[-4000:]
        self.log.flush()
        self.log.seek(0)
        return self.log.read()[-4000:]

    def stop(self) -> int:
        """SIGTERM, then SIGKILL after 20 s; returns the exit code. Idempotent."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if not self.proc.stdout.closed:
            self.proc.stdout.close()
        if not self.log.closed:
            self.log.close()
        return self.proc.returncode
