"""Browser daemon: headless Chromium (selenium) on the live-view page; executes my key
commands from a FIFO (one line each) and writes the page's state after each."""

import json
import os
import sys
import tempfile
import time

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys

from hil.view.chromium import CHROME_FLAGS, CHROMEDRIVER, CHROMIUM

url, fifo, out = sys.argv[1], "/tmp/drv/cmd", "/tmp/drv/out.txt"
K = {
    "Up": Keys.ARROW_UP,
    "Down": Keys.ARROW_DOWN,
    "Left": Keys.ARROW_LEFT,
    "Right": Keys.ARROW_RIGHT,
    "a": "a",
    "z": "z",
    "Space": " ",
    "q": "q",
}
opts = webdriver.ChromeOptions()
opts.binary_location = str(CHROMIUM)
for f in (*CHROME_FLAGS, f"--user-data-dir={tempfile.mkdtemp(prefix='drv-chromium-')}"):
    opts.add_argument(f)
drv = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
drv.get(url)
time.sleep(3)
drv.find_element(By.TAG_NAME, "body").click()
JS = (
    "const v = window.rtView; const g = (i) => document.getElementById(i).innerText;"
    "return {mode: g('mode'), trial: g('trial'), goal: g('goal'), ee: g('ee'),"
    " user: g('user'), posted: v && v.posted, errors: v && v.postErrors};"
)


def look(seq, note):
    s = drv.execute_script(JS)
    with open(out + ".tmp", "w") as f:
        f.write(f"{seq} {note} {json.dumps(s)}\n")
    os.replace(out + ".tmp", out)


if not os.path.exists(fifo):
    os.mkfifo(fifo)
look(0, "ready")
seq = 0
while True:
    with open(fifo) as f:
        for line in f:
            w = line.split()
            if not w:
                continue
            seq += 1
            try:
                if w[0] == "hold":  # hold KEY [KEY2] SECONDS: key-down(s), wait, key-up(s)
                    keys, t = [K[k] for k in w[1:-1]], float(w[-1])
                    a = ActionChains(drv)
                    for k in keys:
                        a = a.key_down(k)
                    a.perform()
                    time.sleep(t)
                    a = ActionChains(drv)
                    for k in keys:
                        a = a.key_up(k)
                    a.perform()
                elif w[0] == "tap":
                    ActionChains(drv).key_down(K[w[1]]).key_up(K[w[1]]).perform()
                elif w[0] == "exit":
                    drv.quit()
                    sys.exit(0)
                look(seq, line.strip())
            except Exception as e:  # noqa: BLE001
                with open(out, "w") as f2:
                    f2.write(f"{seq} ERROR {e!r}\n")
