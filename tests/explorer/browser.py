"""Headless Chromium for the explorer's tests (Debian's chromium and chromium-driver, which `.ci/run` installs
where missing), and the JavaScript that reads the page's Bokeh models and finds elements in its shadow DOM."""

import shutil
import time

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--autoplay-policy=no-user-gesture-required", "--window-size=1400,1300")
# a model of the page by name, and an element found through every shadow root (Bokeh 3 draws its widgets in them)
FIND = """
window._model = (name) => Bokeh.documents[0].get_model_by_name(name);
window._find = (selector, root = document) => {
  const hit = root.querySelector(selector);
  if (hit) return hit;
  for (const node of root.querySelectorAll('*')) {
    if (node.shadowRoot) { const inner = window._find(selector, node.shadowRoot); if (inner) return inner; }
  }
  return null;
};
window._view = (name) => {
  const model = window._model(name);
  for (const root of Object.values(Bokeh.index)) { const v = root.owner.get_one(model); if (v) return v; }
  return null;
};
"""


def chromium():
    """A headless Chromium driven by selenium; one line naming the packages where they are missing."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    browser, driver = shutil.which("chromium"), shutil.which("chromedriver")
    assert browser and driver, ("the explorer's browser tests need Debian's chromium and chromium-driver"
                                " (apt-get install chromium chromium-driver; .ci/run installs them)")
    options = webdriver.ChromeOptions()
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.binary_location = browser
    return webdriver.Chrome(service=Service(driver), options=options)


def wait_for(driver, script: str, timeout: float = 60.0, *args):
    """Run `script` (after FIND) until it returns something truthy; that value (AssertionError at the timeout)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            value = driver.execute_script(FIND + script, *args)
        except Exception:  # noqa: BLE001 (the page is still loading Bokeh)
            value = None
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"the page did not answer {script.strip()[:120]!r} within {timeout:g} s")
        time.sleep(0.1)


def image(driver, name: str = "heatmap-image"):
    """The heatmap image's cells as the page holds them: (shape, values with None for NaN)."""
    return wait_for(driver, f"""
const m = window._model('{name}'); if (!m || !m.data_source.data.image.length) return null;
const img = m.data_source.data.image[0];
return [img.shape, Array.from(img).map(v => Number.isNaN(v) ? null : v)];""")


def click_cell(driver, x: float, y: float, figure: str = "heatmap-figure") -> None:
    """A real mouse click on the heatmap at page coordinates (x, y)."""
    from selenium.webdriver.common.action_chains import ActionChains

    cx, cy = wait_for(driver, f"""
const v = window._view('{figure}'); if (!v) return null;
const r = v.canvas_view.el.getBoundingClientRect();
return [r.left + v.frame.x_scale.compute({x}), r.top + v.frame.y_scale.compute({y})];""")
    actions = ActionChains(driver)
    actions.w3c_actions.pointer_action.move_to_location(int(round(cx)), int(round(cy)))
    actions.w3c_actions.pointer_action.click()
    actions.perform()


def choose(driver, select_name: str, label: str) -> None:
    """Pick an option of a Bokeh Select as a user does, by the text it shows: the <select> element's value
    (Bokeh's options carry their labels) and its change event."""
    wait_for(driver, f"""
const view = window._view('{select_name}'); if (!view) return null;
const el = view.shadow_el.querySelector('select'); if (!el) return null;
el.value = arguments[0]; el.dispatchEvent(new Event('change', {{bubbles: true}})); return el.value === arguments[0];""",
             10, label)
