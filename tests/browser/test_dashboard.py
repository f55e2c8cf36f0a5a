"""The coach's dashboard in a real browser: the first look after `startlab up`, the whole
story from a new athlete to a compared simulation (on a desktop and on a tablet), keyboard
reach, and another team's coach refused every page of this one."""

from __future__ import annotations

import csv
import io
import re
import time

import pytest

from tests.browser.conftest import (
    DESKTOP,
    TABLET,
    Server,
    Watched,
    log_in,
    open_page,
    synthetic_trial_files,
    wait_until,
)


def wait_for_demo_fit(page, server: Server) -> None:  # noqa: ANN001
    """On the simulations list until the demo tracking fit has succeeded."""
    page.goto(server.url + "/jobs")
    deadline = server.started + 600
    demo = page.locator("tr:has(a:has-text('ergometer-tracking'))").last  # the oldest one
    while demo.count() == 0 or "succeeded" not in demo.locator(".status").inner_text():
        assert time.monotonic() < deadline, "the demo tracking fit did not finish"
        time.sleep(2)
        page.reload()


def test_first_look_shows_the_demo_result(server: Server, desktop: Watched):
    """On an empty database `startlab up` seeds a synchronised demo trial and simulations of
    it: a newcomer logs in and sees a result with plots and a comparison. (How soon after
    start is a benchmark figure: bench/bench_pages.py prints it; here it only has to come.)"""
    log_in(desktop, server)
    page = desktop.page
    wait_for_demo_fit(page, server)
    page.locator("tr:has(a:has-text('ergometer-tracking'))").last.locator("a").first.click()
    page.click("#open-result")
    page.wait_for_selector("#comparison-table tbody tr")
    print(f"demo result shown {time.monotonic() - server.started:.1f} s after `startlab up`")
    rows = page.locator("#comparison-table tbody tr").all_inner_texts()
    assert any(r.startswith("Crank Torque") for r in rows)
    desktop.draw_all_plots()
    desktop.shot("demo-result")


def _walk(w: Watched, server: Server, tmp_path, seed: int) -> None:  # noqa: ANN001
    page = w.page
    log_in(w, server)
    # a new athlete: the settings contract's refusal next to the field, then saved
    page.click("text=New athlete")
    page.fill("#name", f"Rider {seed}")
    page.select_option("#sex", "female")
    page.fill("#height_m", "1.1")
    page.fill("#mass_kg", "60")
    page.click("button:text('Save')")
    assert "height_m" in page.url or page.locator(".field.invalid #height_m").count() == 1
    assert "greater than 1.2" in page.locator(".field.invalid .message").first.inner_text()
    page.fill("#height_m", "1.70")
    page.click("button:text('Save')")
    page.wait_for_url(re.compile(r"/athletes/\d+$"))
    page.fill("input[name=location]", "Lab 2")
    page.click("button:text('New session')")
    page.wait_for_url(re.compile(r"/sessions/\d+$"))
    page.select_option("select[name=kind]", "ergometer_seated")
    page.fill("input[name=label]", "sprint")
    page.click("button:text('New trial')")
    page.wait_for_url(re.compile(r"/trials/\d+$"))
    trial_url = page.url
    # upload a multi-device trial at once: one row per file with what was read
    files = synthetic_trial_files(tmp_path, seed)
    page.set_input_files("#file-input", [str(f) for f in files])
    wait_until(
        page, f"() => document.querySelectorAll('#recordings tbody tr').length == {len(files)}"
    )
    rows = page.locator("#recordings tbody tr")
    for i, f in enumerate(files):
        assert f.name in rows.nth(i).inner_text()
    assert page.locator("#recordings tr.failed").count() == 0
    w.shot("uploaded")
    # sync: the offsets appear, every stream on one clock
    page.click("#sync-button")
    page.wait_for_selector("#sync-table td.offset:not(:text('—'))")
    offsets = page.locator("#sync-table tbody tr td.offset").all_inner_texts()
    assert sum(o != "—" for o in offsets) >= 4
    page.wait_for_selector("#sync-panel .plot")
    w.shot("synchronised")
    # a manual nudge: the override is stored and shown, the panel re-plotted
    row = page.locator("#sync-table tbody tr[data-stream='torque']")
    row.locator("input[name=offset_s]").fill("0.125")
    row.locator("button:text('Set')").click()
    page.wait_for_selector("#sync-table tr[data-stream='torque'] .tag:text('manual')")
    assert page.locator("#sync-table tr[data-stream='torque'] td.offset").inner_text() == "0.12500"
    page.wait_for_selector("#sync-panel .plot")
    page.locator("#sync-table tr[data-stream='torque'] button:text('Automatic')").click()
    page.wait_for_selector("#sync-table tr[data-stream='torque']:not(:has(.tag))")
    page.click("#sync-button")  # back to the automatic estimate
    page.wait_for_selector("#sync-table tr[data-stream='torque'] td.offset:not(:text('0.12500'))")
    # a small tracking fit and a small predictive sprint, each watched to 100 %
    for kind in ("ergometer-tracking", "ergometer-predictive"):
        page.goto(trial_url)
        page.click("text=Simulate")
        page.click(f".tabs a[href*='kind={kind}']")
        page.fill("#duration", "1")
        page.click("summary:text('Advanced')")
        page.fill("#solver-mesh", "15")
        page.fill("#solver-max_meshes", "2")
        page.uncheck("#solver-jit")
        page.click("button:text('Run')")
        page.wait_for_url(re.compile(r"/jobs/\d+$"))
        page.wait_for_selector("#open-result", timeout=180_000)
        assert page.locator(".progress").get_attribute("aria-valuenow") in ("100", "100.0")
        assert page.locator("#status").inner_text() == "succeeded"
    # the tracking fit's result: the comparison table's numbers, every plot drawn
    page.goto(server.url + "/jobs")
    page.click("tr:has(a:has-text('ergometer-tracking')) a >> nth=0")
    page.click("#open-result")
    page.wait_for_selector("#comparison-table tbody tr")
    values = {}
    for row in page.locator("#comparison-table tbody tr").all():
        label, r = row.locator("th").inner_text(), row.locator("td").first.inner_text()
        values[label] = float(r)
    assert values["Crank Torque"] > 0.9 and -1 <= min(values.values()) <= 1
    w.draw_all_plots()
    assert page.locator("#result-plots .plot").count() >= 10
    w.shot("result")
    # export a table as CSV
    with page.expect_download() as dl:
        page.click("#comparison a:text('CSV')")
    table = list(csv.DictReader(io.StringIO(dl.value.path().read_text())))
    assert {"label", "R"} <= set(table[0]) and len(table) == len(values)
    page.click("header button:text('Log out')")
    page.wait_for_url("**/login")
    page.goto(server.url + "/athletes")
    assert "/login" in page.url  # the session is gone


def test_the_coach_walk_on_a_desktop(server: Server, desktop: Watched, tmp_path):
    _walk(desktop, server, tmp_path, seed=101)


def test_the_coach_walk_on_a_tablet(server: Server, browser, tmp_path):  # noqa: ANN001
    w = open_page(browser, "tablet", TABLET)
    try:
        _walk(w, server, tmp_path, seed=202)
        assert w.page.evaluate("document.documentElement.scrollWidth") <= TABLET["width"]
    finally:
        w.shot("last")
        w.page.context.close()
    assert w.problems == [], w.problems


FOCUSABLE = (
    "a[href], button, input:not([type=hidden]):not([hidden]), select, textarea, [tabindex='0']"
)


@pytest.mark.parametrize("path", ["/athletes/new", "/jobs/new?kind=standing-start", "/trials/1"])
def test_every_control_is_reachable_by_keyboard(server: Server, desktop: Watched, path: str):
    log_in(desktop, server)
    page = desktop.page
    page.goto(server.url + path)
    page.evaluate("document.querySelectorAll('details').forEach(d => d.open = true)")
    controls = page.evaluate(
        f"""() => {{
          const all = [...document.querySelectorAll("{FOCUSABLE}")]
            .filter(e => e.offsetParent !== null);
          all.forEach((e, i) => e.dataset.kbi = i);
          return all.length;
        }}"""
    )
    reached: set = set()
    for _ in range(10 * controls):  # plots add their own focusable tool buttons
        page.keyboard.press("Tab")
        reached.add(page.evaluate("document.activeElement.dataset.kbi"))
        if len(reached - {None}) == controls:
            break
    reached.discard(None)
    unreachable = "e => e.offsetParent !== null && e.tabIndex < 0"
    missing = page.evaluate(
        f'[...document.querySelectorAll("{FOCUSABLE}")].filter({unreachable}).length'
    )
    never = page.evaluate(
        """(reached) => [...document.querySelectorAll("[data-kbi]")]
              .filter(e => !reached.includes(e.dataset.kbi)).map(e => e.outerHTML.slice(0, 120))""",
        sorted(reached),
    )
    assert missing == 0 and never == [], never


def test_another_teams_coach_gets_404_on_every_page(server: Server, browser):  # noqa: ANN001
    server.cli(
        "user",
        "create",
        "--email",
        "rival@other.team",
        "--team",
        "Rival Team",
        STARTLAB_PASSWORD="other-team-pass-7",
    )
    w = open_page(browser, "rival", DESKTOP)
    w.allowed.add("/")  # every refusal here is expected
    try:
        log_in(w, server, "rival@other.team", "other-team-pass-7")
        urls = [
            "/athletes/1",
            "/athletes/1/edit",
            "/sessions/1",
            "/trials/1",
            "/trials/1/figures/sync.json",
            "/trials/1/figures/signals.json",
            "/jobs/1",
            "/jobs/1/events",
            "/results/1",
            "/results/1/figures.json",
            "/results/1/comparison?trial_id=2",
            "/results/1/comparison/figures.json?trial_id=2",
            "/results/1/tables/convergence.csv",
            "/results/1/trajectory.csv",
            "/results/1/recording.viser",
            "/results/1/recording.viser?ghost=0&align=crank",
            "/results/1/viewer.html",
        ]
        for url in urls:
            r = w.page.request.get(server.url + url)
            assert r.status == 404, (url, r.status)
        for url, form in [
            ("/athletes/1", {"name": "x"}),
            ("/jobs/1/cancel", {}),
            ("/trials/1/sync", {}),
        ]:
            csrf = w.page.locator("meta[name=csrf-token]").get_attribute("content")
            r = w.page.request.post(server.url + url, form={**form, "csrf": csrf})
            assert r.status == 404, (url, r.status)
    finally:
        w.page.context.close()


def _run_from_form(page, server: Server, path: str, fields: dict[str, str]) -> None:  # noqa: ANN001
    page.goto(server.url + path)
    page.click("summary:text('Advanced')")
    for selector, value in fields.items():
        page.fill(selector, value)
    page.uncheck("#solver-jit")
    page.click("button:text('Run')")
    page.wait_for_url(re.compile(r"/jobs/\d+$"))


def test_a_multistart_and_a_failed_simulation(server: Server, desktop: Watched):
    """A multi-start (a sweep over the initial guess) lists its points with links and the
    spread of the optima; a simulation that cannot finish says why in words."""
    log_in(desktop, server)
    page = desktop.page
    small = {"#duration": "1", "#solver-mesh": "10", "#solver-max_meshes": "1"}
    _run_from_form(
        page,
        server,
        "/jobs/new?kind=sweep&of=ergometer-predictive&preset=multistart",
        {**small, "#grid-0-values": "60, 75, 90"},
    )
    page.wait_for_selector("#open-result", timeout=180_000)
    page.click("#open-result")
    assert page.locator("#sweep-table tbody tr").count() == 3
    assert page.locator("#sweep-table tbody tr a[href^='/results/']").count() == 3
    assert "Spread over the starts" in page.locator("h2").all_inner_texts()[1]
    assert page.locator("#spread tbody tr").count() >= 2
    desktop.draw_all_plots()
    desktop.shot("multistart")
    # 1.5 s: not within the store's 10 % of the 1 s starts just solved, which would give even
    # 2 iterations their stored answer (worker/problems/store.py)
    failing = {**small, "#duration": "1.5", "#solver-max_iter": "2"}
    _run_from_form(page, server, "/jobs/new?kind=ergometer-predictive", failing)
    page.wait_for_selector("#status:text('failed')", timeout=120_000)
    reason = page.locator("#job .error").inner_text()
    assert reason.startswith("the solver did not converge: Maximum_Iterations_Exceeded"), reason


def figure_pixels(png: bytes) -> tuple[int, int]:
    """(blue, red) pixels of a screenshot of the WebGL canvas: the simulation's blue
    (31, 119, 180) and the measurement's red (214, 39, 40), as the renderer shades them."""
    import io as _io

    import numpy as np
    from PIL import Image

    rgb = np.asarray(Image.open(_io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    blue = (b > 150) & (b > r + 40) & (g > r)
    red = (r > 170) & (r > g + 50) & (r > b + 50)
    return int(blue.sum()), int(red.sum())


def _viewer_frame(page):  # noqa: ANN001, ANN202
    page.wait_for_selector("#viewer")
    frame = page.frame_locator("#viewer")
    frame.locator(".mantine-Slider-root").wait_for(timeout=60_000)
    return frame


def test_the_viewer_plays_the_result_beside_the_plots(server: Server, desktop: Watched):
    """The demo tracking fit in viser's client: the figure is drawn (the canvas holds the
    simulation's blue and the measurement's red), it moves (two screenshots differ, the
    readout's time advances), and the adapter of viewer_sync.js follows and seeks it."""
    log_in(desktop, server)
    page = desktop.page
    wait_for_demo_fit(page, server)  # the demo's first job
    page.goto(server.url + "/results/1")
    frame = _viewer_frame(page)
    canvas = frame.locator("canvas:visible").first
    page.locator("#viewer").scroll_into_view_if_needed()
    # from the start: seek to 0 (the player pauses there), then play
    viewer_time = "() => window.startlabViewer.playerTime(document.getElementById('viewer'))"
    wait_until(page, viewer_time.replace("=> ", "=> null !== "), timeout_s=60)
    page.evaluate("() => window.startlabViewer.seek(document.getElementById('viewer'), 0)")
    frame.locator("button:has(.tabler-icon-player-play-filled)").click()
    first_time = page.evaluate(viewer_time)  # the time first: a screenshot can take a second
    # advances (how fast depends on the load: 0.04 s in 300 ms in one CI run)
    wait_until(page, f"() => ({viewer_time})() > {first_time + 0.1}", timeout_s=20)
    first_shot = canvas.screenshot()
    for _ in range(40):  # how soon the next frame is drawn depends on the load
        page.wait_for_timeout(250)
        if canvas.screenshot() != first_shot:
            break
    else:
        raise AssertionError("the scene does not move")
    readout = frame.locator("input[inputmode=decimal]")  # the player's time field
    blue, red = figure_pixels(canvas.screenshot())
    # hundreds of the simulation's pixels; the ghost's red is drawn too (how much of it shows
    # depends on the pose: it overlaps the simulation where the fit is close)
    assert blue > 200 and red > 20, (blue, red)
    # the cursor of the plots vs time follows the viewer's time
    desktop.draw_all_plots()
    wait_until(page, "() => document.querySelector('#result-plots .plot[data-cursor]') !== null")
    # ... also on the plots vs crank angle (at the angle of that instant)
    wait_until(
        page,
        "() => [...document.querySelectorAll('#result-plots .plot[data-cursor]')]"
        ".some(p => p.layout.xaxis.title.text.endsWith('(rev)'))",
    )
    # clicking a plot vs time seeks the viewer there (the player pauses at that instant)
    plot = page.locator("#result-plots .plot[data-cursor]").first
    plot.scroll_into_view_if_needed()
    box = plot.locator(".nsewdrag").first.bounding_box()
    plot.locator(".nsewdrag").first.click(
        position={"x": box["width"] * 0.5, "y": box["height"] * 0.5}
    )
    page.wait_for_timeout(300)
    target = float(plot.get_attribute("data-cursor"))
    now = page.evaluate("() => window.startlabViewer.playerTime(document.getElementById('viewer'))")
    assert now == pytest.approx(target, abs=0.03), (now, target)
    page.wait_for_timeout(300)
    assert float(readout.input_value()) == pytest.approx(target, abs=0.06)
    desktop.shot("viewer")
    # the same crank angle instead of the same time; a download that plays offline
    page.select_option("select[name=align]", "crank")
    page.wait_for_url("**align=crank**")
    _viewer_frame(page)
    with page.expect_download() as download:
        page.click("text=Download as HTML")
    html = download.value.path().read_text()
    assert "__VISER_EMBED_DATA__" in html and "<canvas" not in html[:200]


def test_a_recording_needs_a_session(server: Server):
    import httpx

    for url in ("/results/1/recording.viser", "/results/1/viewer.html"):
        r = httpx.get(server.url + url)
        assert r.status_code == 401, (url, r.status_code)
    assert httpx.get(server.url + "/viewer/").status_code == 200  # the client itself is public
