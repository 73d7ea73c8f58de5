"""hil.human.keys: the paper's layout, down/up semantics, the stop key, the self-release of a
held key (terminals), thread safety, garbage events."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from hil.human.keys import LAYOUT, STOP_KEY, KeyState
from rtctl.errors import ConfigError


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_layout_is_the_papers_keyboard():
    # docs/sources.md#law: Up +x, Down -x, Left +y, Right -y, a +z, z -z, Space stop
    want = {"ArrowUp": [1, 0, 0], "ArrowDown": [-1, 0, 0], "ArrowLeft": [0, 1, 0]}
    want |= {"ArrowRight": [0, -1, 0], "a": [0, 0, 1], "z": [0, 0, -1]}
    assert set(LAYOUT) == set(want) and STOP_KEY == " "
    for key, d in want.items():
        ks = KeyState()
        ks.set(key, True)
        assert ks.direction().tolist() == d and ks.direction().dtype == np.int64
        ks.set(key, False)
        assert ks.direction().tolist() == [0, 0, 0]


def test_diagonals_cancelling_and_case():
    ks = KeyState()
    ks.set("ArrowUp", True)
    ks.set("ArrowLeft", True)
    ks.set("Z", True)  # Shift or Caps Lock held: still the z key
    assert ks.direction().tolist() == [1, 1, -1]
    ks.set("ArrowDown", True)  # opposite keys cancel on their axis
    assert ks.direction().tolist() == [0, 1, -1]
    ks.set("z", False)  # released in the other case
    assert ks.direction().tolist() == [0, 1, 0]
    assert ks.held() == ("ArrowUp", "ArrowDown", "ArrowLeft")


def test_stop_key_releases_everything_and_its_key_up_does_nothing():
    ks = KeyState()
    for k in ("ArrowUp", "a", "ArrowRight"):
        ks.set(k, True)
    ks.set(" ", True)
    assert ks.direction().tolist() == [0, 0, 0] and ks.stops == 1
    ks.set(" ", False)
    ks.set("a", True)
    assert ks.direction().tolist() == [0, 0, 1]
    ks.release_all()
    assert ks.direction().tolist() == [0, 0, 0]


@pytest.mark.parametrize("junk", ["Shift", "x", "", "ArrowUpArrowUp", None, 3, b"a", ["a"]])
def test_garbage_keys_are_ignored(junk):
    ks = KeyState()
    ks.set("a", True)
    ks.set(junk, True)  # type: ignore[arg-type]
    ks.set(junk, False)  # type: ignore[arg-type]
    assert ks.direction().tolist() == [0, 0, 1] and ks.events == 1


def test_a_held_key_releases_itself_without_a_key_up():
    clock = Clock()
    ks = KeyState(hold_s=0.6, repeat_hold_s=0.15, clock=clock)
    ks.set("ArrowUp", True)
    clock.t += 0.59  # the terminal's repeat delay: still held
    assert ks.direction().tolist() == [1, 0, 0]
    ks.set("ArrowUp", True)  # the first repeat renews by repeat_hold_s from now...
    clock.t += 0.1
    assert ks.direction().tolist() == [1, 0, 0]  # ...but never shortens the first hold
    clock.t += 0.06
    assert ks.direction().tolist() == [0, 0, 0]  # no repeat for 0.16 s: released
    # a stuck key (its key-up lost for good) ends hold_s after its last key-down
    ks.set("a", True)
    clock.t += 0.61
    assert ks.direction().tolist() == [0, 0, 0] and ks.held() == ()


def test_without_hold_a_key_stays_down_until_its_key_up():
    clock = Clock()
    ks = KeyState(clock=clock)
    ks.set("a", True)
    clock.t += 3600.0
    assert ks.direction().tolist() == [0, 0, 1]


@pytest.mark.parametrize(
    "kw",
    [
        {"hold_s": 0},
        {"hold_s": -1.0},
        {"hold_s": float("nan")},
        {"repeat_hold_s": float("inf")},
        {"layout": {"q": (3, 1)}},
        {"layout": {"q": (0, 2)}},
    ],
)
def test_bad_settings_are_config_errors(kw):
    with pytest.raises(ConfigError):
        KeyState(**kw)


def test_thread_safe_under_concurrent_writers_and_a_reader():
    ks = KeyState()
    stop = threading.Event()
    bad: list[list[int]] = []

    def writer(key: str) -> None:
        for i in range(20_000):
            ks.set(key, i % 2 == 0)
        ks.set(key, False)

    def reader() -> None:
        while not stop.is_set():
            d = ks.direction()
            if d.shape != (3,) or np.abs(d).max() > 1:
                bad.append(d.tolist())

    threads = [threading.Thread(target=writer, args=(k,)) for k in LAYOUT]
    r = threading.Thread(target=reader)
    r.start()
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    stop.set()
    r.join(timeout=10)
    assert not bad and ks.direction().tolist() == [0, 0, 0]
    assert ks.events == len(LAYOUT) * 20_001


def test_quit_key_releases_everything_and_is_counted():
    ks = KeyState()
    ks.set("ArrowUp", True)
    ks.set("Q", True)
    ks.set("q", False)
    assert ks.direction().tolist() == [0, 0, 0] and ks.quits == 1


def test_the_pages_keys_let_go_when_the_page_stops_renewing_them():
    """The browser page's dead-man: a key-down the page no longer renews (the page closed, frozen
    or cut off) is released :data:`PAGE_HOLD_S` after the last renewal; renewals at the page's
    rate hold it."""
    from hil.human.keys import PAGE_HOLD_S, PAGE_RENEW_S, page_keys

    now = [0.0]
    keys = page_keys(clock=lambda: now[0])
    keys.set("ArrowUp", True)
    for _ in range(20):  # 2 s held, renewed at the page's rate
        now[0] += PAGE_RENEW_S
        assert keys.direction().tolist() == [1, 0, 0]
        keys.set("ArrowUp", True)
    now[0] += PAGE_HOLD_S - 0.01
    assert keys.held() == ("ArrowUp",)
    now[0] += 0.02  # the page went silent: no key-up will ever come
    assert keys.held() == () and not keys.direction().any()


def test_the_page_renews_its_keys_at_the_rate_the_run_expects():
    import re
    from pathlib import Path

    from hil.human.keys import PAGE_HOLD_S, PAGE_RENEW_S

    js = (Path(__file__).resolve().parents[2] / "hil/view/static/view.js").read_text()
    (ms,) = re.findall(r"const RENEW_MS = (\d+);", js)
    assert int(ms) / 1000 == PAGE_RENEW_S and PAGE_HOLD_S >= 3 * PAGE_RENEW_S
    assert "setInterval(() => { held.forEach((k) => post(k, true, true)); }, RENEW_MS)" in js


def test_a_key_still_repeating_at_a_trial_boundary_never_drives_the_next_trial():
    """A terminal's z held down through the grasp kept repeating into the next trial, which
    then started with its clock running and the hand 7 cm low. After release_all(mute=True)
    (every trial's start) those repeats are ignored; a new press after the repeats stop, or a
    key that was not held, counts at once."""
    clock = Clock()
    ks = KeyState(hold_s=0.7, repeat_hold_s=0.15, clock=clock)

    def repeats(key: str, seconds: float, every: float = 0.04) -> list[list[int]]:
        seen = []
        for _ in range(round(seconds / every)):
            ks.set(key, True)
            seen.append(ks.direction().tolist())
            clock.t += every
        return seen

    repeats("z", 1.0)
    assert ks.direction().tolist() == [0, 0, -1]
    ks.release_all(mute=True)  # the next trial starts while z still repeats
    assert ks.direction().tolist() == [0, 0, 0]
    assert repeats("z", 1.0) == [[0, 0, 0]] * 25  # the same hold goes on: never taken
    ks.set("ArrowUp", True)  # a key that was not held is a press at once
    assert ks.direction().tolist() == [1, 0, 0]
    ks.set("ArrowUp", False)
    clock.t += 0.16  # z silent longer than a repeat period: let go
    ks.set("z", True)
    assert ks.direction().tolist() == [0, 0, -1]  # a new press
    # with key-ups (the page): muted until its key-up, whatever renewals come first
    page = KeyState(hold_s=0.35, repeat_hold_s=0.35, clock=clock)
    page.set("a", True)
    page.release_all(mute=True)
    for _ in range(5):
        clock.t += 0.1
        page.set("a", True)
        assert page.direction().tolist() == [0, 0, 0]
    page.set("a", False)
    page.set("a", True)
    assert page.direction().tolist() == [0, 0, 1]
    # a plain release (focus lost, device gone) mutes nothing
    ks.release_all()
    ks.set("z", True)
    assert ks.direction().tolist() == [0, 0, -1]
