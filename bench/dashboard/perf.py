"""The experiment page of a big experiment in headless chromium: first paint, and when the summary,
the runs table, the heat map, the first and all box plots appear (docs/dashboard.md, "Measured").
Usage: /usr/bin/python3 bench/dashboard/perf.py HTTP_PORT EXPERIMENT_ID RUNS [SCREENSHOT.png [CHART]]
against a dolsimd serving a finished experiment of RUNS succeeded runs. CHART: the box plot to wait
for, chart-efficiency (prey retrieval, default) or chart-entropy (SANET: it holds one value per
run and sample time, so "all" is RUNS times the sample times)."""
import json
import sys
import time
from selenium import webdriver
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.chrome.service import Service
PORT, EID, RUNS = sys.argv[1], sys.argv[2], int(sys.argv[3])
SHOT = sys.argv[4] if len(sys.argv) > 4 else "big.png"
CHART = sys.argv[5] if len(sys.argv) > 5 else "chart-efficiency"
o = Options()
for a in ["--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1400,1000", "--disable-dev-shm-usage"]:
    o.add_argument(a)
d = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=o)
try:
    d.get(f"http://127.0.0.1:{PORT}/ui/app.css")  # origin
    # Long tasks from the start of the page load.
    t0 = time.time()
    d.get(f"http://127.0.0.1:{PORT}/#/experiments/{EID}")
    d.execute_script("""window.__long = []; new PerformanceObserver(l => l.getEntries().forEach(e => window.__long.push([Math.round(e.startTime), Math.round(e.duration)]))).observe({type: 'longtask', buffered: true});""")
    def js(s): return d.execute_script(s)
    marks = {}
    while time.time() - t0 < 120:
        time.sleep(0.05)
        now = js("return Math.round(performance.now())")
        if 'summary' not in marks and js("return document.querySelectorAll('#summary-table tbody tr').length") > 0: marks['summary'] = now
        if 'runs' not in marks and js("return document.querySelectorAll('#runs-table tbody tr').length") > 0: marks['runs'] = now
        if 'heat' not in marks and js("return !!Chart.getChart(document.getElementById('chart-heat'))"): marks['heat'] = now
        n, boxes = js("const c = Chart.getChart(document.getElementById('" + CHART + "')); return c ? [c.$stats.reduce((a, s) => a + (s ? s.n : 0), 0), c.$stats.length] : [0, 0]")
        if n and 'box_first' not in marks: marks['box_first'] = now
        per_run = 1 if CHART == "chart-efficiency" or not n else boxes // max(1, len(js("return [...new Set(Chart.getChart(document.getElementById('" + CHART + "')).data.labels.map(l => l.split(',')[0]))]")))
        if n == RUNS * per_run: marks['box_all'] = now; break
        time.sleep(0.05)
    paint = js("return performance.getEntriesByType('paint').map(e => [e.name, e.startTime])")
    nav = js("const n = performance.getEntriesByType('navigation')[0]; return [n.domContentLoadedEventEnd, n.loadEventEnd]")
    # Responsiveness while it loads: the tab answers a script at once.
    requests = js("return performance.getEntriesByType('resource').filter(e => e.name.includes('/v1/')).length")
    print(json.dumps({"marks_s": marks, "api_requests": requests, "paint_ms": paint, "nav_ms": nav,
                      "long_tasks_ms": sorted(js("return window.__long"), key=lambda x: -x[1])[:10], "n_long": len(js("return window.__long"))}))
    h = js("return document.body.scrollHeight"); d.set_window_size(1400, min(h + 100, 5000)); time.sleep(0.5)
    d.save_screenshot(SHOT)
finally:
    d.quit()
