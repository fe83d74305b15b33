"""The browser labeller on frames of the bundled sample, twice the working width as a camera
writes them: its HTTP interface, and a real headless Chromium clicking regions."""

import json
import os
import shutil
import threading
import urllib.error
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest

from rlseg_core.config.registry import Registry
from rlseg_core.errors import DatasetError
from rlseg_core.io.dataset import sample_dataset_path
from rlseg_core.labelling.server import make_server
from rlseg_core.labelling.session import PROGRESS_FILE, LabelSession

FRAMES = ("0003", "0218", "0060")
CAMERA = "width: 640\nheight: 480\nK: [518.86, 0.0, 325.58, 0.0, 519.47, 253.74, 0.0, 0.0, 1.0]\n"


@pytest.fixture
def camera(tmp_path) -> Path:
    """A camera folder of three sample frames at 640x480; the first keeps its NYUv2 labels."""
    sample, folder = sample_dataset_path(), tmp_path / "cam"
    for sub in ("rgb", "depth", "label"):
        (folder / sub).mkdir(parents=True)
    for f in FRAMES:
        rgb = cv2.imread(str(sample / "rgb" / f"{f}.jpg"))
        depth = cv2.imread(str(sample / "depth" / f"{f}.png"), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(folder / "rgb" / f"{f}.png"), cv2.resize(rgb, (640, 480)))
        big = cv2.resize(depth, (640, 480), interpolation=cv2.INTER_NEAREST)
        cv2.imwrite(str(folder / "depth" / f"{f}.png"), big)
    label = cv2.imread(str(sample / "label40" / f"{FRAMES[0]}.png"), cv2.IMREAD_UNCHANGED)
    big_label = cv2.resize(label, (640, 480), interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(folder / "label" / f"{FRAMES[0]}.png"), big_label)
    (folder / "camera_info.yaml").write_text(CAMERA)
    return folder


@pytest.fixture
def served(camera):
    session = LabelSession(camera, "mug", Registry())
    server = make_server(session)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05})
    thread.start()
    yield session, server
    server.shutdown()
    server.server_close()
    thread.join()


def request(url, body=None, headers=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=30) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def decoded(png: bytes, flags=cv2.IMREAD_UNCHANGED) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(png, np.uint8), flags)


def test_a_new_class_joins_the_folders_label_space(served, camera):
    session, server = served
    status, body = request(server.url + "api/state")
    state = json.loads(body)
    assert status == 200 and state["class"] == {"name": "mug", "id": 41}
    assert state["frames"] == sorted(FRAMES) and state["start"] == 0
    recorded = json.loads((camera / "label_space.json").read_text())
    assert recorded["classes"][-1] == "mug" and len(recorded["classes"]) == 41


def test_saving_gives_the_edited_regions_their_class_at_the_images_size(served, camera):
    session, server = served
    first = session.frame_ids.index(FRAMES[0])
    status, png = request(server.url + f"api/frames/{first}/regions.png")
    bgr = decoded(png, cv2.IMREAD_COLOR).astype(np.int64)
    regions = bgr[..., 2] + 256 * bgr[..., 1] + 65536 * bgr[..., 0]
    assert status == 200 and regions.shape == (240, 320)
    assert np.array_equal(regions, session.regions(FRAMES[0]))
    before = cv2.imread(str(camera / "label" / f"{FRAMES[0]}.png"), cv2.IMREAD_UNCHANGED)
    mug, cleared = int(regions[120, 160]), int(regions[10, 10])
    status, body = request(
        server.url + f"api/frames/{first}", {"edits": {str(mug): 41, str(cleared): 0}}
    )
    assert status == 200
    after = cv2.imread(str(camera / "label" / f"{FRAMES[0]}.png"), cv2.IMREAD_UNCHANGED)
    up = np.kron(regions, np.ones((2, 2), np.int64))  # the 640x480 pixels of each region
    assert after.shape == (480, 640)
    assert (after[up == mug] == 41).all() and (after[up == cleared] == 0).all()
    untouched = (up != mug) & (up != cleared)
    assert np.array_equal(after[untouched], before[untouched])
    changed = np.count_nonzero(after != before)
    assert json.loads(body)["changed_pixels"] == changed > 0
    _, label_png = request(server.url + f"api/frames/{first}/label.png")
    assert (decoded(label_png)[regions == mug] == 41).all()


def test_a_session_resumes_at_the_first_frame_not_saved(served, camera):
    session, server = served
    request(server.url + "api/frames/0", {"edits": {}})
    progress = json.loads((camera / "label" / PROGRESS_FILE).read_text())
    assert progress == {"mug": [session.frame_ids[0]]}
    assert (camera / "label" / f"{session.frame_ids[0]}.png").is_file()
    again = LabelSession(camera, "mug", Registry())
    assert again.state()["start"] == 1 and again.class_id == 41  # read from label_space.json
    assert LabelSession(camera, "cup", Registry()).state()["start"] == 0


@pytest.mark.parametrize(
    "edits, message",
    [
        ({"99999": 41}, "no region"),
        ({"3": 42}, "class id 0..41"),
        ({"3": True}, "class id 0..41"),
        (["3"], "edits must map"),
    ],
)
def test_bad_edits_are_refused_and_write_nothing(served, camera, edits, message):
    _, server = served
    before = {p.name: p.read_bytes() for p in (camera / "label").iterdir()}
    status, body = request(server.url + "api/frames/1", {"edits": edits})
    assert status == 400 and message in json.loads(body)["error"]
    assert {p.name: p.read_bytes() for p in (camera / "label").iterdir()} == before


def test_only_this_servers_pages_reach_it(served):
    _, server = served
    assert request(server.url + "api/state", headers={"Host": "evil.example:80"})[0] == 403
    port = server.server_address[1]
    foreign = {"Origin": "http://evil.example", "Host": f"127.0.0.1:{port}"}
    assert request(server.url + "api/frames/0", {"edits": {}}, foreign)[0] == 403
    assert request(server.url + "api/frames/9/rgb.png")[0] == 404
    with pytest.raises(Exception, match="loopback"):
        make_server(served[0], host="0.0.0.0")


def test_a_folder_that_is_not_a_camera_folder_is_refused():
    with pytest.raises(DatasetError, match="not a camera folder"):
        LabelSession(sample_dataset_path(), "mug", Registry())


def _chromium():
    browser, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if browser is None or driver is None:
        if os.environ.get("CI"):
            pytest.fail("CI installs chromium and chromium-driver for the labeller's test")
        pytest.skip("needs chromium and chromedriver")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
    ):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(driver), options=options)


def test_clicking_regions_in_a_real_browser_writes_the_label_png(served, camera):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    session, server = served
    frame_id = session.frame_ids[0]
    regions = session.regions(frame_id)
    kept, undone = (120, 160), (200, 40)
    assert regions[kept] != regions[undone]
    browser = _chromium()
    try:
        browser.get(server.url)
        wait = WebDriverWait(browser, 60)
        wait.until(lambda b: b.find_element(By.TAG_NAME, "body").get_attribute("data-ready"))
        canvas = browser.find_element(By.ID, "view")
        zoom = canvas.size["width"] / regions.shape[1]

        def click(yx):
            dx = (yx[1] + 0.5) * zoom - canvas.size["width"] / 2
            dy = (yx[0] + 0.5) * zoom - canvas.size["height"] / 2
            ActionChains(browser).move_to_element_with_offset(canvas, dx, dy).click().perform()

        click(kept)
        click(undone)
        browser.find_element(By.ID, "undo").click()  # takes back the second region
        browser.find_element(By.ID, "save").click()
        wait.until(
            lambda b: (
                b.find_element(By.TAG_NAME, "body").get_attribute("data-frame") == "1"
                and b.find_element(By.TAG_NAME, "body").get_attribute("data-ready")
            )
        )
        assert "1 saved" in browser.find_element(By.ID, "status").text
    finally:
        browser.quit()
    label = cv2.imread(str(camera / "label" / f"{frame_id}.png"), cv2.IMREAD_UNCHANGED)
    up = np.kron(regions, np.ones((2, 2), regions.dtype))
    assert (label[up == regions[kept]] == 41).all()
    before = cv2.resize(
        cv2.imread(str(sample_dataset_path() / "label40" / f"{frame_id}.png"), 0),
        (640, 480),
        interpolation=cv2.INTER_NEAREST,
    )
    assert np.array_equal(label[up != regions[kept]], before[up != regions[kept]])
