"""The reproduction page (index.html of `acrobot-mj reproduce`) in a real browser: headless Chromium (Debian's
package, installed by scripts/setup.sh) opens it from disk; every image must have loaded, the video its metadata,
and the claims table must hold a row per claim of claims.json. The screenshot is kept as a test artifact:
$TEST_ARTIFACTS/index_html.png when TEST_ARTIFACTS is set, else results/test-artifacts/index_html.png in this
checkout. Without Chromium the browser tests are skipped, except in CI (CI=true), where they fail.

The page is the one of the README's `bash scripts/run.sh` (tests/test_readme.py runs it anyway; the run is
shared, not repeated), or of a reproduce run here when the README shows no such command.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from test_readme import README, readme_commands, run_group

REPO = Path(__file__).resolve().parents[1]
RUN_SH = "bash scripts/run.sh"
README_RUN = next((c for _, c in readme_commands(README.read_text()) if c.partition(" #")[0].strip() == RUN_SH), None)
#: the flags for a headless Chromium as root on a machine with no network (no sandbox: root has none)
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage", "--hide-scrollbars", "--mute-audio")
BUDGET_MS = 10_000  # virtual time the page gets to load (the probe finishes as soon as the video's metadata is in)

pytestmark = [pytest.mark.render, pytest.mark.usefixtures("gl_backend"),
              pytest.mark.xdist_group(run_group(README_RUN) if README_RUN else "report-html")]

#: appended to a copy of the page: once the page and the video's metadata (or an error) are in, writes what
#: loaded as JSON into <pre id="probe">, which --dump-dom prints
PROBE = """
<pre id="probe">pending</pre>
<script>
function report() {
  const v = document.querySelector("video");
  const out = {
    images: Array.from(document.images).map(i => ({alt: i.alt, complete: i.complete, naturalWidth: i.naturalWidth})),
    video: v && {readyState: v.readyState, duration: v.duration, error: v.error && v.error.code,
                 videoWidth: v.videoWidth, src: (v.currentSrc || "").slice(0, 30)},
    claims: Array.from(document.querySelectorAll("#claims tbody tr")).map(r => r.dataset.key),
    versions: Array.from(document.querySelectorAll("#versions th")).map(h => h.textContent),
  };
  document.getElementById("probe").textContent = JSON.stringify(out);
}
window.addEventListener("load", () => {
  const v = document.querySelector("video");
  if (!v || v.readyState >= 1) { report(); return; }
  v.addEventListener("loadedmetadata", report);
  v.addEventListener("error", report, true);
  setTimeout(report, 8000);
});
</script>
"""


def _chromium() -> str:
    """The Chromium executable; skipped without one, except under CI=true, where that fails the test."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if found := shutil.which(name):
            return found
    message = "no Chromium: scripts/setup.sh installs Debian's package chromium when run as root"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(message)
    pytest.skip(message)


def _browse(chromium: str, page: Path, profile: Path, *action: str) -> subprocess.CompletedProcess:
    profile.mkdir(parents=True, exist_ok=True)
    run = subprocess.run([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--window-size=1280,3600",
                          f"--virtual-time-budget={BUDGET_MS}", *action, page.as_uri()],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    return run


@pytest.fixture(scope="module")
def reproduced(readme_runs, tmp_path_factory) -> tuple[subprocess.CompletedProcess, Path]:
    """A reproduce run and the folder it wrote (the README's `bash scripts/run.sh`, else one made here)."""
    if README_RUN is not None:
        run, work = readme_runs(README_RUN)
        assert run.returncode == 0, run.stderr[-2000:]
        return run, work / "results"
    out = tmp_path_factory.mktemp("reproduce") / "results"
    run = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", "reproduce", "--out-dir", str(out)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    return run, out


@pytest.fixture(scope="module")
def results(reproduced) -> Path:
    return reproduced[1]


@pytest.fixture(scope="module")
def loaded(results, tmp_path_factory) -> dict:
    """What Chromium loaded of the page: a copy of the folder, the page with the probe appended, --dump-dom."""
    chromium = _chromium()
    work = tmp_path_factory.mktemp("browser")
    copy = shutil.copytree(results, work / "results")
    probe = copy / "probe.html"
    probe.write_text((copy / "index.html").read_text(encoding="utf-8").replace("</body>", PROBE + "</body>"),
                     encoding="utf-8")
    dom = _browse(chromium, probe, work / "profile", "--dump-dom").stdout
    m = re.search(r'<pre id="probe">(.*?)</pre>', dom, re.S)
    assert m and m.group(1) != "pending", f"the probe did not run: {dom[-1000:]}"
    return json.loads(html.unescape(m.group(1)))


def test_every_image_of_the_page_loads(loaded):
    images = loaded["images"]
    assert len(images) >= 4, images  # Fig. 2, 4, 5 and 6
    assert all(i["complete"] and i["naturalWidth"] > 0 for i in images), images


def test_the_video_loads_its_metadata(loaded):
    v = loaded["video"]
    assert v is not None, "no <video> on the page"
    assert v["error"] is None and v["readyState"] >= 1 and v["duration"] > 0 and v["videoWidth"] > 0, v


def test_the_claims_table_has_a_row_per_claim_and_the_versions(loaded, results):
    claims = json.loads((results / "claims.json").read_text())["claims"]
    assert loaded["claims"] == list(claims)  # every claim, in order
    assert {"acrobot-mj", "MuJoCo", "numpy", "python-control", "Python", "platform"} <= set(loaded["versions"])


def test_the_page_is_self_contained_and_written_atomically(results):
    text = (results / "index.html").read_text(encoding="utf-8")
    assert not re.search(r'(src|href)="(https?:)?//', text), "the page fetches something from elsewhere"
    assert "acrobot-mj reproduce --out-dir results" in text  # the command that made it
    assert not list(results.glob("*.part")) and not list(results.glob(".index*"))


def test_a_screenshot_of_the_page_is_kept(results, tmp_path):
    """The page as a person sees it, kept as an artifact (see the module's docstring for where)."""
    shot = tmp_path / "index_html.png"
    _browse(_chromium(), results / "index.html", tmp_path / "profile", f"--screenshot={shot}")
    import matplotlib.image

    img = matplotlib.image.imread(shot)
    assert img.shape[0] >= 1000 and img.shape[1] >= 1000 and img[..., :3].std() > 0.05  # not a blank page
    dest = Path(os.environ["TEST_ARTIFACTS"]) if os.environ.get("TEST_ARTIFACTS") else REPO / "results" / "test-artifacts"
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy2(shot, dest / shot.name)
    print(f"screenshot: {dest / shot.name}")


def test_reproduce_prints_a_short_summary_before_the_table_and_no_bar_into_a_pipe(reproduced):
    """The first line counts the claims and gives (26)'s switch time and peak torque rounded, with units, as
    claims.json has them at full precision; then the table; stderr (a pipe here) has no progress bar."""
    run, results = reproduced
    data = json.loads((results / "claims.json").read_text())
    holds = [c["holds"] for c in data["claims"].values()]
    first, table = run.stdout.split("\n", 1)
    assert first.startswith(f"claims of the paper: {holds.count(True)} hold, {holds.count(False)} fail,"
                            f" {holds.count(None)} without a pass/fail reading (of {len(holds)})")
    assert f"switched at {data['p26']['switch_time']:.3f} s, peak torque {data['p26']['peak_torque'][0]:.4g} N m" in first
    assert table.lstrip("\n").startswith("| claim |")
    assert "\r" not in run.stderr and "it/s" not in run.stderr and "frame/s" not in run.stderr
