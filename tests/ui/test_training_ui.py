"""Training on the simulator in the browser (issue 7): the first admin → the Training page →
the ``sensor_dropout`` scenario at ×2 on person4 → the banner on every page → hatch, raise and
fit from Live with no clinical patient → the scripted fault fires (shown) → the trainee's
E-STOP → the debrief with the reaction time; Repair, Reset, Stop; the training session kept
out of the clinical history; the strategy comparison drawn (three strategies on each joint's
chart) with its metric table. Screenshots go to test-output/ui/ like the other UI tests."""

from __future__ import annotations

import re
from pathlib import Path

from playwright.sync_api import Browser, expect

from tests.ui.conftest import ADMIN, Service
from tests.ui.test_caregiver_ui import new_page, shot, state_is


def test_training_scenario_estop_debrief_and_compare(
    browser: Browser, service: Service, shots: Path
) -> None:
    page = new_page(browser, service.base)
    # -- the first admin (a fresh service: this module has its own)
    page.goto("/")
    expect(page.locator("#setup-title")).to_have_text("First start")
    page.fill("#setup-name", ADMIN[0])
    page.fill("#setup-password", ADMIN[1])
    page.fill("#setup-again", ADMIN[1])
    page.get_by_role("button", name="Create the admin").click()
    state_is(page, "Stowed", 10)
    banner = page.locator("#training-banner")
    expect(banner).to_be_hidden()  # clinical use
    nav = page.locator("nav.pages")

    # -- the Training page: person4, sensor_dropout (its scripted fault described), ×2
    nav.get_by_role("link", name="Training").click()
    expect(page.locator("#training-now")).to_contain_text("Clinical use")
    page.select_option("#train-patient", "person4")
    page.select_option("#train-strategy", "favic")
    page.select_option("#train-scenario", "sensor_dropout")
    expect(page.locator("#train-scenario-desc")).to_contain_text("3.5 s after the fit command")
    expect(page.locator("#train-scenario-desc")).to_contain_text("P2,1")
    page.select_option("#train-speed", "2")
    page.locator("#btn-training-start").click()
    expect(banner).to_be_visible()
    expect(page.locator("#training-banner-text")).to_have_text(
        "Training — A sensor drops out on person4 (BMI 24.2), ×2")
    expect(page.locator("#training-fired")).to_have_text("0 of 1 scripted fault fired")
    expect(page).to_have_title(re.compile("^Training · "))
    shot(page, shots, "11-training-setup")

    # -- Live: no clinical patient to choose; hatch, raise, fit
    nav.get_by_role("link", name="Live").click()
    expect(banner).to_be_visible()  # on every page
    expect(page.locator("#fit-patient")).to_be_hidden()
    expect(page.locator("#fit-virtual")).to_contain_text("Virtual patient person4")
    page.locator("#btn-hatch").click()
    expect(page.locator("#btn-hatch")).to_have_attribute("aria-pressed", "true")
    page.locator("#btn-raise").click()
    state_is(page, "Raised", 15)
    expect(page.locator("#fit-strategy")).to_have_value("favic")
    page.locator("#btn-fit").click()
    expect(page.locator("#live-state")).to_have_text(re.compile("Fitting|Fault"))
    # -- the scripted fault fires (fit + 3.5 s of simulator time, 1.75 s at ×2): the UI says so
    expect(banner).to_have_attribute("data-fired", "1", timeout=15_000)
    expect(page.locator("#training-banner-fired")).to_contain_text("1 of 1")
    expect(page.locator("#fit-virtual-fired")).to_contain_text("stopped giving readings")
    expect(page.locator("#live-events")).to_contain_text("P2,1")
    page.wait_for_timeout(500)  # the trainee takes a moment
    page.locator("#estop").click()
    state_is(page, "Emergency stop", 5)
    panel = page.locator("#fault-panel")
    expect(panel).to_be_visible()
    expect(page.locator("#fault-training")).to_be_visible()  # Repair, then Reset
    shot(page, shots, "12-live-training-fault")

    # -- the debrief: the fault that fired, the supervisor, the trainee, the reaction time
    banner.get_by_role("link", name="Debrief").click()
    reaction = page.locator("#debrief-reaction-s")
    expect(reaction).to_have_text(re.compile(r"^\d+\.\d\d s$"))
    seconds = float(reaction.inner_text().split()[0])
    assert 0.2 <= seconds <= 10.0, seconds  # the trainee's own seconds (the run was ×2)
    expect(page.locator("#debrief-reaction-text")).to_contain_text(
        f"{ADMIN[0]} pressed E-STOP {seconds:.2f} s after the fault fired")
    expect(page.locator("#debrief-reaction-text")).to_contain_text("simulator time at ×2")
    expect(page.locator("#debrief-fired")).to_contain_text("P2,1")
    expect(page.locator("#debrief-supervisor li[data-code]").first).to_be_visible()
    expect(page.locator("#debrief-supervisor")).to_contain_text("no valid reading")
    expect(page.locator("#debrief-actions li[data-command='estop']")).to_contain_text(
        "pressed E-STOP")
    expect(page.locator("#debrief-timeline tr[data-kind='scenario']")).to_have_count(1)
    shot(page, shots, "13-debrief")

    # -- Repair, Reset, back to stowed; Stop training: the banner goes
    nav.get_by_role("link", name="Live").click()
    page.locator("#btn-repair").click()
    expect(page.locator("#btn-reset")).to_be_enabled()
    page.locator("#btn-reset").click()
    state_is(page, "Stowed", 30)
    nav.get_by_role("link", name="Training").click()
    page.locator("#btn-training-stop").click()
    expect(banner).to_be_hidden()
    expect(page.locator("#training-now")).to_contain_text("Clinical use")

    # -- history: clinical by default (the training session is not there), training on demand
    nav.get_by_role("link", name="History").click()
    expect(page.locator("#hist-training")).to_have_value("false")
    expect(page.locator("#sessions-table tbody")).to_contain_text("No session matches.")
    page.select_option("#hist-training", "true")
    row = page.locator("#sessions-table tr[data-session]").first
    expect(row).to_contain_text("person4")
    expect(row.locator(".tag")).to_have_text("training")
    shot(page, shots, "14-history-training")

    # -- the strategy comparison: CIC, AVIC, FAVIC overlaid per joint, the metric table
    page.goto(f"{service.base}/#/training/compare")
    page.select_option("#compare-patient", "person2")
    page.fill("#compare-hold", "2")
    page.locator("#btn-compare").click()
    charts = page.locator("#compare-charts .chart")
    expect(charts).to_have_count(4, timeout=60_000)
    for j in range(1, 5):
        chart = page.locator(f"#compare-chart-{j}")
        expect(chart).to_have_attribute("data-strategies", "cic,avic,favic")
        expect(chart.locator("canvas")).to_have_count(1)
        labels = chart.locator(".u-legend .u-label").all_inner_texts()
        assert {"CIC", "AVIC", "FAVIC", "target"} <= set(labels), labels
    expect(page.locator("#compare-table tbody tr")).to_have_count(12)  # 4 joints × 3
    expect(page.locator("#compare-summary tbody tr")).to_have_count(3)
    expect(page.locator("#compare-table td.best").first).to_be_visible()
    page.wait_for_timeout(300)
    shot(page, shots, "15-compare")
    page.context.close()
