"""The Python client against dolsimd with --auth-tokens and TLS (issue 10, item 4).

Starts $DOLSIM_DOLSIMD on 127.0.0.1 (ephemeral ports, no workers: nothing runs) with a token file
whose hashes this test computes itself (hashlib's SHA-256, the format `dolsim admin hash-token`
prints), and once with a certificate made here with the openssl command. Only the processes this
test started are ever signalled.
"""

import hashlib
import os
import shutil
import subprocess
import tempfile
import unittest

import grpc

from dolsim import Client, DolsimError
from dolsimd_proc import Dolsimd

SPEC = {"name": "python-auth", "seed": 1, "instances": 1,
        "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [2],
                     "densities": [0.01], "policies": ["VARIABLE_DELTA"], "durationS": 60}}
READER = "py-reader-token-0123456789"
SUBMITTER = "py-submitter-token-0123456789"


class TokenTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="dolsim-python-auth-")
        tokens = os.path.join(cls.tmp, "tokens")
        with open(tokens, "w") as f:
            for token, principal, role in ((READER, "rita", "reader"),
                                           (SUBMITTER, "sam", "submitter")):
                f.write(f"{hashlib.sha256(token.encode()).hexdigest()} {principal} {role}\n")
        cls.server = Dolsimd(cls.tmp, "--auth-tokens", tokens, db_name="auth.db", workers=0, http=False)

    @classmethod
    def tearDownClass(cls):
        cls.server.stop()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_token_argument_and_environment(self):
        saved = os.environ.pop("DOLSIM_TOKEN", None)
        try:
            with Client(self.server.grpc, timeout=10) as anonymous:
                with self.assertRaises(DolsimError) as ctx:
                    anonymous.experiments()
                self.assertEqual(ctx.exception.code, grpc.StatusCode.UNAUTHENTICATED)
            with Client(self.server.grpc, timeout=10, token="wrong-token-0123456789") as wrong:
                with self.assertRaises(DolsimError) as ctx:
                    wrong.experiments()
                self.assertEqual(ctx.exception.code, grpc.StatusCode.UNAUTHENTICATED)

            with Client(self.server.grpc, timeout=10, token=SUBMITTER) as sam:
                eid = sam.submit(SPEC)
                self.assertEqual(sam.experiment(eid).owner, "sam")
                # The futures path (results() fetches many runs at once) carries the token too:
                # the queued run is refused as not finished, not as unauthenticated.
                from dolsim.v1 import service_pb2
                with self.assertRaises(DolsimError) as ctx:
                    sam._unary_many(sam._traces, "GetRunResult",
                                    [service_pb2.GetRunResultRequest(run_id=1)])
                self.assertEqual(ctx.exception.code, grpc.StatusCode.FAILED_PRECONDITION)
            os.environ["DOLSIM_TOKEN"] = READER
            with Client(self.server.grpc, timeout=10) as rita:
                table = rita.experiments()
                self.assertIn(eid, list(table["id"]))
                self.assertEqual(list(table[table["id"] == eid]["owner"]), ["sam"])
                with self.assertRaises(DolsimError) as ctx:
                    rita.cancel(eid)
                self.assertEqual(ctx.exception.code, grpc.StatusCode.PERMISSION_DENIED)
                with self.assertRaises(DolsimError) as ctx:
                    rita.submit(SPEC)
                self.assertEqual(ctx.exception.code, grpc.StatusCode.PERMISSION_DENIED)
        finally:
            os.environ.pop("DOLSIM_TOKEN", None)
            if saved is not None:
                os.environ["DOLSIM_TOKEN"] = saved

    def test_bad_token_is_refused_before_any_call(self):
        with self.assertRaises(ValueError):
            Client(self.server.grpc, token="two words")


class TlsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        openssl = shutil.which("openssl")
        if openssl is None:
            raise unittest.SkipTest("no openssl command")
        cls.tmp = tempfile.mkdtemp(prefix="dolsim-python-tls-")
        p = lambda name: os.path.join(cls.tmp, name)  # noqa: E731
        ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
        with open(p("ext"), "w") as f:
            f.write("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
        for args in (["req", *ec, "-x509", "-keyout", p("ca.key"), "-out", p("ca.pem"), "-days",
                      "1", "-subj", "/CN=dolsim python test CA"],
                     ["req", *ec, "-keyout", p("server.key"), "-out", p("server.csr"), "-subj",
                      "/CN=localhost"],
                     ["x509", "-req", "-in", p("server.csr"), "-CA", p("ca.pem"), "-CAkey",
                      p("ca.key"), "-CAcreateserial", "-out", p("server.pem"), "-days", "1",
                      "-extfile", p("ext")]):
            subprocess.run([openssl, *args], check=True, capture_output=True)
        cls.ca = p("ca.pem")
        cls.server = Dolsimd(cls.tmp, "--tls-cert", p("server.pem"), "--tls-key", p("server.key"),
                             db_name="auth.db", workers=0, http=False)

    @classmethod
    def tearDownClass(cls):
        cls.server.stop()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_tls_ca(self):
        with Client(self.server.grpc, timeout=10, tls_ca=self.ca) as c:
            self.assertEqual(len(c.experiments()), 0)
        with Client(self.server.grpc, timeout=3) as plain:
            with self.assertRaises(DolsimError):
                plain.experiments()
        with self.assertRaises(ValueError):
            Client(self.server.grpc, tls_ca=os.path.join(self.tmp, "missing.pem"))


if __name__ == "__main__":
    unittest.main()
