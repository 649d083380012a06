"""The dashboard (issue 13) in a real browser: Debian's chromium, headless, through chromedriver.

Starts $DOLSIM_DOLSIMD on loopback ports with a fresh database, submits a prey-retrieval and a SANET
experiment over REST, and drives the page served at / as a user would: the list shows the
experiment with its progress rising, then SUCCEEDED; the experiment page's charts hold the data
(read from the Chart.js instances: series, points, per-run counts); a run page draws every robot's
P_l and its state transitions and zooms on the wheel; a spec with an out-of-range density gets the
server's message beside that field; an experiment submitted from the page is cancelled from it.
Screenshots go to $DOLSIM_ARTEFACTS (the build tree). Only the dolsimd this test started is
signalled.
"""

import json
import os
import re
import shutil
import tempfile
import time
import unittest
import urllib.request

from selenium import webdriver
from selenium.common.exceptions import TimeoutException
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.actions.wheel_input import ScrollOrigin
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

from dolsimd_proc import Dolsimd  # tests/python, on PYTHONPATH (tests/CMakeLists.txt)

FORAGING = {"name": "browser-foraging", "seed": 11, "instances": 2,
            "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [2, 4],
                         "densities": [0.01, 0.03], "densityChanges": [{"atS": 450, "density": 0.04}],
                         "policies": ["VARIABLE_DELTA", "ALWAYS_OUT"], "durationS": 900,
                         # 4 ms physics steps (default 20 ms): five times the work, so that the
                         # list's 1.5 s polls see the 16 runs in progress on an idle machine too.
                         "timing": {"physicsStepS": 0.004}}}
CELLS = 8  # 2 policies x 2 group sizes x 2 densities
# A sweep over the mote grid (issue 11 item 7): the boxes and their bounds are per level.
SANET = {"name": "browser-sanet", "seed": 12, "instances": 2,
         "factors": [{"path": "scenario.moteGridN", "values": [3, 5]}],
         "sanet": {"robots": [4], "helpDensities": [50e-6], "durationS": 600,
                   "measurement": {"entropyPeriodS": 60, "snapshotPeriodS": 60,
                                   "upperBoundStarts": 4}}}
# Long enough to be cancelled while it runs: 40 runs of an hour.
LONG = {"name": "browser-cancel", "seed": 13, "instances": 10,
        "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [4],
                     "densities": [0.01, 0.02], "policies": ["VARIABLE_DELTA", "ALWAYS_OUT"],
                     "durationS": 3600}}
BAD = {"name": "browser-bad", "seed": 1, "instances": 2,
       "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [2],
                    "densities": [0.01, -0.5], "policies": ["VARIABLE_DELTA"], "durationS": 600}}


class DashboardTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="dolsim-browser-")
        cls.shots = os.environ.get("DOLSIM_ARTEFACTS") or os.path.join(cls.tmp, "shots")
        os.makedirs(cls.shots, exist_ok=True)
        # From another directory than the build tree: the page is embedded in the binary.
        # One worker: the foraging experiment's 16 runs then last several of the list's 1.5 s
        # polls even on an idle machine (with two, an idle CI machine ran them in about 2 s and
        # the list saw a single value between 0 and 1).
        cls.server = Dolsimd(cls.tmp, db_name="browser.db", workers=1, required=True, cwd=cls.tmp)
        cls.base = f"http://{cls.server.http}"
        opts = Options()
        for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                  "--window-size=1400,1000", "--no-first-run", "--disable-extensions",
                  f"--user-data-dir={os.path.join(cls.tmp, 'chrome')}"):
            opts.add_argument(a)
        opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        driver = shutil.which("chromedriver") or "/usr/bin/chromedriver"
        try:
            cls.d = webdriver.Chrome(service=Service(driver), options=opts)
        except Exception:
            cls.server.stop()
            raise
        cls.d.set_script_timeout(20)

    @classmethod
    def tearDownClass(cls):
        cls.d.quit()
        cls.server.stop()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    # ---- helpers ----
    def rest(self, path, body=None):
        req = urllib.request.Request(self.base + path, method="POST" if body is not None else "GET",
                                     data=json.dumps(body).encode() if body is not None else None,
                                     headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=30) as r:
            return json.loads(r.read())

    def wait(self, cond, timeout=60, what="condition"):
        try:
            return WebDriverWait(self.d, timeout, poll_frequency=0.1).until(lambda d: cond())
        except TimeoutException:
            self.shot(f"timeout-{re.sub(r'[^a-z0-9]+', '-', what.lower())}")
            raise AssertionError(f"timed out waiting for {what}")

    def js(self, script, *args):
        return self.d.execute_script(script, *args)

    def shot(self, name):
        height = self.js("return document.body.scrollHeight")
        self.d.set_window_size(1400, min(max(height, 900) + 40, 5000))
        time.sleep(0.3)
        self.d.save_screenshot(os.path.join(self.shots, f"{name}.png"))
        self.d.set_window_size(1400, 1000)

    def chart(self, canvas_id):
        """What the Chart.js instance on the canvas holds: labels, and per dataset its type,
        label and data (floating bars as [from, to]), plus the box statistics if a box plot."""
        return self.js("""
            const c = Chart.getChart(document.getElementById(arguments[0]));
            if (!c) return null;
            return {kind: c.$kind || c.config.type, labels: c.data.labels,
                    selected: c.$selected === undefined ? null : c.$selected,
                    stats: c.$stats || null,
                    datasets: c.data.datasets.map(d => ({type: d.type || c.config.type, label: d.label,
                        data: d.data, counts: d.counts || null}))};""", canvas_id)

    def console_errors(self):
        return [e for e in self.d.get_log("browser") if e["level"] == "SEVERE"]

    # ---- the test: one flow, as a user goes through the pages ----
    def test_dashboard(self):
        # The list is open before the submissions, so that it sees them from their start.
        self.d.get(self.base + "/")
        foraging = self.rest("/v1/experiments", {"spec": FORAGING})
        sanet = self.rest("/v1/experiments", {"spec": SANET})
        fid, sid = foraging["id"], sanet["id"]
        total = foraging["runsTotal"]

        # The list: progress rises, then SUCCEEDED, without a reload.
        row = f"#experiments tr[data-id='{fid}']"
        self.wait(lambda: self.d.find_elements(By.CSS_SELECTOR, row), 20, "the list row")
        seen = []
        deadline = time.time() + 120
        while time.time() < deadline:
            got = self.js(f"const r = document.querySelector(\"{row}\"); return r && [r.dataset.state, Number(r.dataset.progress)];")
            if got and (not seen or got != seen[-1]):
                seen.append(got)
                if len(seen) == 3:
                    self.shot("01-list-running")
            if got and got[0] == "SUCCEEDED":
                break
            time.sleep(0.1)
        states = [s for s, _ in seen]
        progress = [p for _, p in seen]
        self.assertEqual(states[-1], "SUCCEEDED", seen)
        self.assertEqual(progress, sorted(progress), f"progress went down: {seen}")
        self.assertGreaterEqual(len({p for p in progress if 0 < p < 1}), 2,
                                f"the list showed no rising progress: {seen}")
        self.assertEqual(progress[-1], 1.0)
        self.assertIn("100.0 %", self.d.find_element(By.CSS_SELECTOR, row).text)
        # The state filter.
        self.d.get(self.base + "/#/?state=FAILED")
        self.wait(lambda: "No experiments" in self.d.find_element(By.ID, "experiments").text, 10,
                  "the FAILED filter")
        self.d.get(self.base + "/#/?state=SUCCEEDED")
        self.wait(lambda: self.d.find_elements(By.CSS_SELECTOR, row), 10, "the SUCCEEDED filter")
        self.shot("02-list-succeeded")

        # The experiment page, reached by its link.
        self.d.find_element(By.CSS_SELECTOR, f"{row} a").click()
        self.wait(lambda: self.d.find_elements(By.CSS_SELECTOR, "#summary-table tbody tr"), 20, "the summary")
        self.assertEqual(len(self.d.find_elements(By.CSS_SELECTOR, "#summary-table tbody tr")), CELLS)

        def boxes_complete(cid):
            c = self.chart(cid)
            return c and sum(s["n"] for s in c["stats"] if s) == total and c
        eff = self.wait(lambda: boxes_complete("chart-efficiency"), 30, "the efficiency box plots")
        perf = self.wait(lambda: boxes_complete("chart-performance"), 10, "the performance box plots")
        for c in (eff, perf):
            self.assertEqual(len(c["labels"]), CELLS)
            quart = next(d for d in c["datasets"] if d["label"] == "quartiles")
            self.assertEqual(sum(1 for q in quart["data"] if q), CELLS)
            self.assertTrue(all(q[0] <= q[1] for q in quart["data"]))
            self.assertEqual([s["n"] for s in c["stats"]], [total // CELLS] * CELLS)
        # Efficiency from the page equals the server's: each box's median is the summary's.
        summary = self.rest(f"/v1/experiments/{fid}/summary")
        medians = {(g["policy"], g["groupSize"], g["density"]): g["medianEfficiency"] for g in summary["groups"]}
        cells = [(p, g, dd) for p in FORAGING["foraging"]["policies"]
                 for g in FORAGING["foraging"]["groupSizes"] for dd in FORAGING["foraging"]["densities"]]
        for cell, s in zip(cells, eff["stats"]):
            self.assertAlmostEqual(s["med"], medians[cell], places=9, msg=str(cell))

        heat = self.wait(lambda: self.chart("chart-heat"), 20, "the heat map")
        self.assertEqual(len(heat["datasets"]), 20)  # value bins (the server's default)
        time_bins = len(heat["labels"])
        self.assertEqual(time_bins, 9)  # 900 s in 100 s bins
        robots_in_cell = 2 * 2  # the first cell: VD, G=2, two instances
        for t in range(time_bins):
            self.assertEqual(sum(d["counts"][t] for d in heat["datasets"]), robots_in_cell, t)
        self.assertEqual(heat["selected"], time_bins - 1)
        slice_ = self.chart("chart-heat-slice")
        self.assertEqual(sum(slice_["datasets"][0]["data"]), robots_in_cell)
        # The time slider moves the outlined bin and the slice.
        self.js("const s = document.getElementById('heat-time'); s.value = 0; s.dispatchEvent(new Event('input'));")
        self.assertEqual(self.chart("chart-heat")["selected"], 0)
        self.assertEqual(self.d.find_element(By.ID, "heat-time-label").text, "0–100 s")
        first = [d["counts"][0] for d in heat["datasets"]]
        self.assertEqual(self.chart("chart-heat-slice")["datasets"][0]["data"], first)

        dol = self.wait(lambda: self.chart("chart-dol"), 10, "the division-of-labour bars")
        self.assertEqual([d["label"] for d in dol["datasets"]], ["foragers", "undecided", "loafers"])
        self.assertEqual(len(dol["labels"]), CELLS * 2)  # at the density change and at the end
        for i in range(len(dol["labels"])):
            self.assertAlmostEqual(sum(d["data"][i] for d in dol["datasets"]), 1.0, places=6)

        self.wait(lambda: self.d.find_elements(By.CSS_SELECTOR, "#fit-table tbody tr"), 20, "the fit")
        fit_rows = self.d.find_elements(By.CSS_SELECTOR, "#fit-table tbody tr")
        self.assertEqual([r.find_element(By.TAG_NAME, "td").text for r in fit_rows],
                         ["VARIABLE_DELTA", "ALWAYS_OUT"])
        self.assertIn("0.65 [0.63, 0.66]", fit_rows[0].text)  # Table 4.4's alpha of VD beside ours
        self.assertEqual(len(self.d.find_elements(By.CSS_SELECTOR, "#runs-table tbody tr")), total)
        # The download buttons: the export archive (GET /v1/experiments/{id}:export), zip and tar.
        for fmt, magic_at, magic in (("zip", 0, "PK"), ("tar", 257, "ustar")):
            link = self.d.find_element(By.ID, f"export-{fmt}")
            self.assertTrue(link.get_attribute("href").endswith(f"/v1/experiments/{fid}:export?format={fmt}"))
            got = self.d.execute_async_script("""
                const done = arguments[arguments.length - 1];
                fetch(arguments[0]).then((r) => r.arrayBuffer().then((b) => done(
                    [r.status, r.headers.get('content-type'), b.byteLength,
                     String.fromCharCode(...new Uint8Array(b.slice(arguments[1], arguments[1] + arguments[2])))])));
                """, link.get_attribute("href"), magic_at, len(magic))
            self.assertEqual(got[0], 200, fmt)
            self.assertEqual(got[1], f"application/{'zip' if fmt == 'zip' else 'x-tar'}")
            self.assertGreater(got[2], 1000, fmt)
            self.assertEqual(got[3], magic, fmt)
        self.shot("03-experiment")

        # A run page from the runs table: VD, G=2 (run index 0).
        self.d.find_element(By.CSS_SELECTOR, "#runs-table tbody tr a").click()
        pl = self.wait(lambda: self.chart("chart-pl"), 20, "the P_l chart")
        self.assertEqual(len(pl["datasets"]), 2)
        for ds in pl["datasets"]:
            self.assertGreaterEqual(len(ds["data"]), 2)
            self.assertEqual(ds["data"][0]["x"], 0)
            self.assertEqual(ds["data"][-1]["x"], 900)
            self.assertTrue(all(0.0015 <= p["y"] <= 0.05 for p in ds["data"]))
        states = self.wait(lambda: self.chart("chart-states"), 10, "the state timeline")
        self.assertIn("SEARCH", [d["label"] for d in states["datasets"]])
        self.assertIn("REST", [d["label"] for d in states["datasets"]])
        self.wait(lambda: self.d.find_elements(By.ID, "run-factors"), 10, "the run's factors")
        self.assertIn("VARIABLE_DELTA", self.d.find_element(By.ID, "run-factors").text)
        self.assertEqual(len(self.d.find_elements(By.CSS_SELECTOR, "#robots-table tbody tr")), 2)
        # Zoom with the wheel, as a user does.
        canvas = self.d.find_element(By.ID, "chart-pl")
        ActionChains(self.d).scroll_from_origin(ScrollOrigin.from_element(canvas), 0, -300).perform()
        lo, hi = self.wait(lambda: (lambda r: r if r[1] - r[0] < 900 else None)(
            self.js("return Chart.getChart(document.getElementById('chart-pl')).$zoom.range();")), 5, "the zoom")
        self.assertGreaterEqual(lo, 0)
        self.assertLessEqual(hi, 900)
        self.shot("04-run")
        self.d.find_element(By.ID, "zoom-reset").click()
        self.assertEqual(self.js("return Chart.getChart(document.getElementById('chart-pl')).$zoom.range();"), [0, 900])

        # Submit: an out-of-range density is refused, the message beside that field.
        before = len(self.rest("/v1/experiments")["experiments"])
        self.d.get(self.base + "/#/submit")
        text = self.wait(lambda: self.d.find_element(By.ID, "spec-text"), 10, "the submit page")
        text.clear()
        text.send_keys(json.dumps(BAD, indent=1))
        self.d.find_element(By.ID, "submit").click()
        err = self.wait(lambda: self.d.find_elements(By.CSS_SELECTOR, "#outline .field-error[data-field='foraging.densities[1]']"),
                        10, "the error beside foraging.densities[1]")[0]
        self.assertIn("-0.5 is out of range; allowed [0, 1]", err.text)
        row = err.find_element(By.XPATH, "./ancestor::tr")
        self.assertEqual(row.get_attribute("data-path"), "foraging.densities[1]")
        self.assertIn("-0.5", row.text)
        self.assertEqual(len(self.d.find_elements(By.CSS_SELECTOR, "#outline .field-error")), 1)
        self.assertEqual(len(self.rest("/v1/experiments")["experiments"]), before)
        self.shot("05-submit-error")

        # Submit a long experiment from the page, then cancel it from its page.
        text.clear()
        text.send_keys(json.dumps(LONG))
        self.d.find_element(By.ID, "submit").click()
        self.wait(lambda: re.search(r"#/experiments/\d+$", self.d.current_url), 10, "the new experiment's page")
        lid = self.d.current_url.rsplit("/", 1)[1]
        self.assertEqual(self.rest(f"/v1/experiments/{lid}")["name"], "browser-cancel")
        self.wait(lambda: self.d.find_elements(By.CSS_SELECTOR, "#exp-header .state[data-state='RUNNING']"), 30, "RUNNING")
        cancel = self.d.find_element(By.ID, "cancel")
        cancel.click()
        # Armed, not yet cancelled. The button disarms itself after 4 s, so nothing slow (no REST
        # call: on a loaded machine one took longer than that) comes between the two clicks.
        self.assertIn("again", cancel.text)
        self.assertTrue(self.d.find_elements(By.CSS_SELECTOR, "#exp-header .state[data-state='RUNNING']"))
        cancel.click()
        self.wait(lambda: self.d.find_elements(By.CSS_SELECTOR, "#exp-header .state[data-state='CANCELLED']"), 20, "CANCELLED")
        self.assertEqual(self.rest(f"/v1/experiments/{lid}")["state"], "CANCELLED")
        self.assertFalse(self.d.find_element(By.ID, "cancel").is_enabled())
        # What had finished, not 100 %.
        self.assertRegex(self.d.find_element(By.ID, "exp-progress").text, r"^cancelled after \d+ of 40 runs$")
        self.shot("06-cancelled")

        # The SANET experiment's page: entropy boxes at the sample times with the bounds, task maps.
        self.wait(lambda: self.rest(f"/v1/experiments/{sid}")["state"] == "SUCCEEDED", 60, "the SANET experiment")
        self.d.get(f"{self.base}/#/experiments/{sid}")
        # Sample times within 600 s: 0, 120 and the duration, at each mote grid; two runs in each box.
        ent = self.wait(lambda: (lambda c: c if c and sum(s["n"] for s in c["stats"] if s) == 2 * 3 * 2 else None)(
            self.chart("chart-entropy")), 30, "the entropy box plots")
        self.assertEqual(ent["labels"], [f"4 robots moteGridN={n}, {t} s" for n in (3, 5) for t in (0, 120, 600)])
        self.assertEqual([s["n"] for s in ent["stats"]], [2] * 6)
        bounds = [d for d in ent["datasets"] if d["label"].startswith(("lower", "upper"))]
        self.assertEqual(len(bounds), 2, ent["datasets"])
        # Each box's bounds are its level's: 9 motes against 25 give other bounds, not one line.
        for d in bounds:
            self.assertEqual(len(set(d["data"][:3])), 1, d)
            self.assertEqual(len(set(d["data"][3:])), 1, d)
        self.assertTrue(any(d["data"][0] != d["data"][3] for d in bounds), bounds)
        for i in range(4):
            task = self.wait(lambda: self.chart(f"chart-task-{i}"), 20, f"task map {i}")
            self.assertEqual(len(task["datasets"]), 10)  # stripes of 0.1 (Figs. 6.10-6.15)
            self.assertGreater(sum(sum(d["counts"]) for d in task["datasets"]), 0)
        self.assertEqual(self.d.find_element(By.ID, "task-title-3").text, "T4_HELP")
        self.shot("07-sanet")

        # Every asset came from dolsimd itself; no script error, no CSP violation.
        origins = self.js("return performance.getEntriesByType('resource').map(e => new URL(e.name).origin);")
        self.assertTrue(origins and all(o == self.base for o in origins), origins)
        errors = [e for e in self.console_errors()
                  if not ("/v1/experiments" in e["message"] and "400" in e["message"])]
        self.assertEqual(errors, [])

    def test_queue_positions(self):
        """Queued experiments show their position in the queue (the runs the server's fair order
        claims before their first), as the REST API gives it: a second dolsimd without workers,
        so that nothing leaves the queue."""
        workdir = os.path.join(self.tmp, "queued")
        os.makedirs(workdir, exist_ok=True)
        server = Dolsimd(workdir, db_name="queued.db", workers=0, required=True, cwd=workdir)
        try:
            base = f"http://{server.http}"
            ids = []
            for i in range(3):
                req = urllib.request.Request(
                    base + "/v1/experiments", method="POST",
                    data=json.dumps({"spec": dict(BAD, name=f"queued-{i}",
                                                  foraging=dict(BAD["foraging"], densities=[0.01]))}).encode(),
                    headers={"Content-Type": "application/json"})
                with urllib.request.urlopen(req, timeout=30) as r:
                    ids.append(json.loads(r.read())["id"])
            with urllib.request.urlopen(base + "/v1/experiments", timeout=30) as r:
                listed = {e["id"]: e for e in json.loads(r.read())["experiments"]}
            # One owner (this loopback client), nothing claimed yet: each experiment waits for one
            # run of each older one (its owner's experiments take turns).
            self.assertEqual([listed[i].get("queuePosition") for i in ids], ["0", "1", "2"])
            self.d.get(base + "/")
            cells = self.wait(lambda: (lambda c: c if len(c) == 3 else None)(
                self.d.find_elements(By.CSS_SELECTOR, "#experiments .queue")), 20, "the queue positions")
            shown = {c.find_element(By.XPATH, "./ancestor::tr").get_attribute("data-id"): c for c in cells}
            for i in ids:
                self.assertEqual(shown[i].get_attribute("data-queue-position"), listed[i]["queuePosition"])
            self.assertIn("next in the queue", shown[ids[0]].text)
            self.assertIn("1 run ahead in the queue", shown[ids[1]].text)
            self.assertIn("2 runs ahead in the queue", shown[ids[2]].text)
            self.shot("08-list-queued")
            self.d.get(f"{base}/#/experiments/{ids[2]}")
            self.wait(lambda: "2 runs ahead in the queue" in self.d.find_element(By.ID, "exp-eta").text, 10,
                      "the queue position on the experiment page")
        finally:
            server.stop()


if __name__ == "__main__":
    unittest.main()
