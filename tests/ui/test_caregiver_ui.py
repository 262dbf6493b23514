"""The caregiver UI end to end (issue 6): first start → the admin → sign in → a patient →
hatch → raise → fit on the simulator until all four joints hold → retract → the session in
the history with its report; E-STOP during a fit latches and the UI shows it, an admin resets;
a lost connection is shown and recovers by itself; a viewer sees the controls disabled."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import httpx
from playwright.sync_api import Browser, Page, expect

from tests.ui.conftest import ADMIN, Service, running

PATIENT = ("W7-031", "Hanna Berg")
TABLET = {"width": 820, "height": 1180}  # a tablet held upright; the layout is 768 px and up


def new_page(browser: Browser, base: str, viewport: dict[str, int] = TABLET) -> Page:
    ctx = browser.new_context(base_url=base, viewport=viewport,  # type: ignore[arg-type]
                              accept_downloads=True)
    page = ctx.new_page()
    page.set_default_timeout(10_000)
    return page


def shot(page: Page, shots: Path, name: str) -> None:
    page.evaluate("window.scrollTo(0, 0)")  # else the sticky header lands mid-picture
    page.screenshot(path=str(shots / f"{name}.png"), full_page=True)


def sign_in(page: Page, name: str, password: str) -> None:
    page.goto("/")
    expect(page.locator("#login-title")).to_be_visible()
    page.fill("#login-name", name)
    page.fill("#login-password", password)
    page.get_by_role("button", name="Sign in").click()
    expect(page.locator("#live-state")).to_be_visible()


def state_is(page: Page, words: str, timeout_s: float) -> None:
    expect(page.locator("#live-state")).to_have_text(words, timeout=timeout_s * 1000)


def test_first_start_fit_and_history(browser: Browser, service: Service, shots: Path) -> None:
    page = new_page(browser, service.base)
    # -- first start: no user yet → the page that creates the first admin
    page.goto("/")
    expect(page.locator("#setup-title")).to_have_text("First start")
    expect(page.locator("#estop")).to_be_visible()  # E-STOP on every page
    shot(page, shots, "01-first-start")
    page.fill("#setup-name", ADMIN[0])
    page.fill("#setup-password", ADMIN[1])
    page.fill("#setup-again", ADMIN[1] + "x")
    page.get_by_role("button", name="Create the admin").click()
    expect(page.get_by_role("alert").filter(has_text="differ")).to_be_visible()
    page.fill("#setup-again", ADMIN[1])
    page.get_by_role("button", name="Create the admin").click()
    expect(page.locator("#live-state")).to_have_text("Stowed")
    # -- sign out, then sign in (a wrong password first)
    page.get_by_role("button", name="Sign out").click()
    expect(page.locator("#login-title")).to_be_visible()
    page.fill("#login-name", ADMIN[0])
    page.fill("#login-password", "not the password")
    page.get_by_role("button", name="Sign in").click()
    expect(page.locator(".msg.err")).to_have_text("Wrong name or password.")
    shot(page, shots, "02-login")
    page.fill("#login-password", ADMIN[1])
    page.get_by_role("button", name="Sign in").click()
    expect(page.locator("#live-state")).to_have_text("Stowed")
    expect(page.locator(".who-name")).to_have_text(f"{ADMIN[0]} · admin")

    # -- add a patient
    page.get_by_role("link", name="Patients").click()
    page.get_by_role("button", name="Add a patient").click()
    form = page.locator("#patient-form")
    form.locator("[name=identifier]").fill(PATIENT[0])
    form.locator("[name=name]").fill(PATIENT[1])
    form.locator("[name=bed]").fill("7")
    form.locator("[name=height_cm]").fill("168")
    form.locator("[name=weight_kg]").fill("64")
    form.get_by_role("button", name="Add").click()
    row = page.locator(f"#patients-table tr[data-id='{PATIENT[0]}']")
    expect(row).to_contain_text(PATIENT[1])
    expect(row).to_contain_text("22.7")  # the BMI the service computed
    page.fill("#patient-search", "nobody-like-this")
    expect(row).to_be_hidden()
    page.fill("#patient-search", "hanna")
    expect(row).to_be_visible()
    shot(page, shots, "03-patients")

    # -- live: the hatch, raise, fit until all four joints hold, retract
    page.get_by_role("link", name="Live").click()
    state_is(page, "Stowed", 5)
    raise_btn, fit_btn = page.locator("#btn-raise"), page.locator("#btn-fit")
    retract_btn = page.locator("#btn-retract")
    expect(raise_btn).to_be_disabled()  # the hip hatch is closed
    expect(fit_btn).to_be_disabled()
    shot(page, shots, "04-live-stowed")
    page.locator("#btn-hatch").click()
    expect(page.locator("#btn-hatch")).to_have_attribute("aria-pressed", "true")
    expect(raise_btn).to_be_enabled()
    raise_btn.click()
    state_is(page, "Raised", 15)
    expect(fit_btn).to_be_enabled()
    page.select_option("#fit-patient", PATIENT[0])
    page.select_option("#fit-strategy", "favic")
    page.fill("#fit-target", "6")
    fit_btn.click()
    expect(page.locator("#live-state")).to_have_text(re.compile("Fitting|Fitted"))
    state_is(page, "Fitted", 40)
    for j in range(1, 5):
        expect(page.locator(f"#joint-{j}-status")).to_have_attribute("data-fitted", "true")
    expect(page.locator("#live-patient")).to_contain_text(PATIENT[1])
    # the charts drew the forces: each joint's last force is near the 6 N target
    stats: dict[str, Any] = page.evaluate("({...window.__shieldcareLive})")
    assert stats["draws"] > 20 and stats["samples"] > 500, stats
    page.wait_for_timeout(1000)
    later: dict[str, Any] = page.evaluate("({...window.__shieldcareLive})")
    # the full 200 Hz, counted between the two frames that counted them (a loaded browser's
    # frames come late)
    span_s = (later["at"] - stats["at"]) / 1000.0
    assert span_s > 0.5, (stats, later)
    assert (later["samples"] - stats["samples"]) / span_s >= 150, (stats, later)
    heads = [page.locator(f"#joint-{j}-status").inner_text() for j in range(1, 5)]
    for text in heads:
        force = float(re.search(r"([\d.]+) N", text).group(1))  # type: ignore[union-attr]
        assert 4.5 < force < 7.5, heads
    # every sensor is coloured: the fitted pairs are in the comfortable band
    bands = page.locator("circle[data-sensor]").evaluate_all(
        "cs => cs.map(c => c.getAttribute('data-band'))")
    assert len(bands) == 7 and bands.count("ok") >= 4, bands
    page.wait_for_timeout(600)  # a few more frames on the charts for the picture
    shot(page, shots, "05-live-fitted")
    expect(retract_btn).to_be_enabled()
    retract_btn.click()
    state_is(page, "Stowed", 30)

    # -- history: the session, its details, report and CSV, the patient's trend
    page.get_by_role("link", name="History").click()
    session = page.locator("#sessions-table tr[data-session]").first
    expect(session).to_contain_text(PATIENT[0])
    expect(session).to_have_attribute("data-outcome", re.compile("fitted|retracted"))
    session_id = session.get_attribute("data-session")
    session.get_by_role("button", name=re.compile("Details")).click()
    expect(page.locator("#session-detail")).to_contain_text(f"Session {session_id}")
    page.fill("#hist-patient", PATIENT[0])
    page.get_by_role("button", name="Show").click()
    expect(page.locator("#trend")).to_contain_text("Trend of")
    expect(page.locator("#trend canvas").first).to_be_visible()
    shot(page, shots, "06-history")
    report = page.request.get(f"/api/v1/sessions/{session_id}/report")
    assert report.status == 200 and "html" in report.headers["content-type"]
    assert PATIENT[0] in report.text()
    csv = page.request.get(f"/api/v1/sessions/{session_id}/samples?format=csv")
    assert csv.status == 200 and csv.text().count("\n") > 100
    with page.expect_popup() as popup:
        page.locator("#sessions-table tr[data-session]").first.get_by_role(
            "link", name=re.compile("Report")).click()
    report_page = popup.value
    report_page.wait_for_load_state()
    expect(report_page.locator("body")).to_contain_text(PATIENT[0])
    shot(report_page, shots, "07-report")
    report_page.close()

    # -- settings: the controller (admin is a supervisor too), users, an API key shown once
    page.get_by_role("link", name="Settings").click()
    expect(page.locator("#ctl-strategy")).to_have_value("favic")
    expect(page.locator("#users-table")).to_contain_text(ADMIN[0])
    page.fill("#new-key-name", "bed-7")
    page.get_by_role("button", name="Create the key").click()
    expect(page.locator("#key-secret")).to_contain_text("sk_")
    expect(page.locator("#keys-table tr[data-key='bed-7']")).to_contain_text("active")
    page.fill("#new-user-name", "vera")
    page.fill("#new-user-password", "viewer password 1")
    page.select_option("#new-user-role", "viewer")
    page.get_by_role("button", name="Add the user").click()
    expect(page.locator("#users-table tr[data-user='vera']")).to_be_visible()
    shot(page, shots, "08-settings")
    page.context.close()


def test_estop_during_fit_latches_and_admin_resets(
    browser: Browser, service: Service, shots: Path
) -> None:
    page = new_page(browser, service.base)
    sign_in(page, *ADMIN)  # the first test created the admin and the patient
    state_is(page, "Stowed", 30)
    hatch = page.locator("#btn-hatch")
    if hatch.get_attribute("aria-pressed") != "true":
        hatch.click()
    page.locator("#btn-raise").click()
    state_is(page, "Raised", 15)
    page.select_option("#fit-patient", PATIENT[0])
    page.locator("#btn-fit").click()
    state_is(page, "Fitting", 5)
    expect(page.locator("#joint-1-status")).not_to_have_attribute("data-phase", "idle")
    page.locator("#estop").click()  # one tap, no confirmation
    state_is(page, "Emergency stop", 3)
    panel = page.locator("#fault-panel")
    expect(panel).to_be_visible()
    expect(panel).to_have_attribute("data-code", "estop")
    expect(panel.locator("#fault-what")).to_contain_text("Emergency stop")
    expect(panel.locator("#fault-todo")).to_contain_text("press Reset")
    for b in ("#btn-raise", "#btn-fit", "#btn-retract"):
        expect(page.locator(b)).to_be_disabled()
    expect(page.locator("#state-pill")).to_have_text("Emergency stop")
    # the latch holds: nothing resumes by itself
    page.wait_for_timeout(1000)
    state_is(page, "Emergency stop", 1)
    shot(page, shots, "09-live-estop")
    page.locator("#btn-reset").click()
    expect(panel).to_be_hidden(timeout=10_000)
    state_is(page, "Stowed", 30)
    page.context.close()


def test_viewer_and_lost_connection(browser: Browser, tmp_path: Path, shots: Path) -> None:
    with running(tmp_path / "data") as svc:
        r = httpx.post(f"{svc.base}/api/v1/setup", json={"name": ADMIN[0], "password": ADMIN[1]})
        assert r.status_code == 201, r.text
        headers = {"X-CSRF-Token": r.json()["csrf_token"]}
        r = httpx.post(f"{svc.base}/api/v1/users", cookies=r.cookies, headers=headers,
                       json={"name": "vera", "password": "viewer password 1", "role": "viewer"})
        assert r.status_code == 201, r.text
        page = new_page(browser, svc.base, {"width": 768, "height": 1024})
        sign_in(page, "vera", "viewer password 1")
        state_is(page, "Stowed", 10)
        # a viewer watches: the shield's controls are disabled, the E-STOP is not
        for b in ("#btn-raise", "#btn-fit", "#btn-retract", "#btn-hatch"):
            expect(page.locator(b)).to_be_disabled()
        expect(page.locator("#estop")).to_be_enabled()
        box = page.locator("#estop").bounding_box()
        assert box is not None and box["height"] >= 44 and box["width"] >= 44
        page.get_by_role("link", name="Patients").click()
        expect(page.get_by_role("button", name="Add a patient")).to_have_count(0)
        page.get_by_role("link", name="Live").click()
        # the service goes away: a clear banner; it comes back: the page reconnects by itself
        svc.stop()
        banner = page.locator("#conn-banner")
        expect(banner).to_be_visible(timeout=8000)
        expect(banner).to_contain_text("Connection to the service lost")
        expect(page.locator("#live-stale")).to_be_visible()  # the state shown is not live
        shot(page, shots, "10-connection-lost")
        svc.start()
        expect(banner).to_be_hidden(timeout=15_000)
        expect(page.locator("#live-stale")).to_be_hidden()
        state_is(page, "Stowed", 10)
        page.context.close()
