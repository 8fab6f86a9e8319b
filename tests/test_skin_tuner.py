"""The automatic skin's hill climb (pycollide/core/_skin.pxd) on made-up counts.

SkinTuner drives the engine's climb with windows given from Python:
window(entries, work, builds, steps) closes one window and returns the skin
chosen for the next.  With n = 1, work = 0 and one build a step, a window's
cost is COST_ENTRY * entries + COST_BUILD: the cost grows with `entries`, so
`_win(c)` is a window of cost rank c.  No clock is involved anywhere.
"""
import numpy as np
import pytest

from pycollide.core._integrate import SKIN_CLIMB, SkinTuner

FORGET = SKIN_CLIMB["forget"]
RUNGS = SKIN_CLIMB["rungs"]


def _win(c):
    """A window of cost rank c (an int >= 0): (entries, work, builds, steps)."""
    return (int(c), 0, 1, 1)


def _tuner(skin0=1.0, skin_min=1e-3, skin_max=1e3):
    t = SkinTuner(skin0, skin_min, skin_max, 1)
    assert t.window(*_win(0)) == skin0          # the first window is not rated
    assert t.windows == 0 and t.cost(0) is None
    return t


def _climb(t, cost_of_rung, nwin):
    """nwin windows, each costing cost_of_rung(the rung it ran on); the rungs chosen."""
    rungs = []
    for _ in range(nwin):
        t.window(*_win(cost_of_rung(t.rung)))
        rungs.append(t.rung)
    return rungs


def test_window_cost_is_the_work_model():
    """cost = COST_ENTRY * E + (COST_VISIT * W + COST_BUILD) * builds / steps,
    E and W per disc and build."""
    t = SkinTuner(0.5, 0.1, 2.0, 1000)
    t.window(0, 0, 4, 10)                       # the first window: not rated
    t.window(4 * 1000 * 7, 4 * 1000 * 20, 4, 50)
    e, w = 28000 / (4.0 * 1000.0), 80000 / (4.0 * 1000.0)
    want = (SKIN_CLIMB["cost_entry"] * e
            + (SKIN_CLIMB["cost_visit"] * w + SKIN_CLIMB["cost_build"]) * (4.0 / 50))
    assert t.cost(0) == want                    # bit for bit: the same arithmetic
    assert t.windows == 1


def test_moves_onward_while_the_cost_falls():
    t = _tuner()
    skins = [t.window(*_win(1000 - 10 * k)) for k in range(8)]
    assert skins == [1.25 ** k for k in range(1, 9)]
    assert t.rung == 8
    # and downwards the same: from rung 0 up is tried first, found dearer
    t = _tuner()
    rungs = _climb(t, lambda k: 500 + 10 * k, 6)
    assert rungs == [1, 0, -1, -2, -3, -4]


def test_turns_back_when_dearer_and_stays_at_a_minimum():
    t = _tuner()
    # rung 0: 100, rung 1: 90, rung 2: 95 -> back to 1, which is then cheaper
    # than both neighbours: it stays
    costs = {0: 100, 1: 90, 2: 95}
    rungs = _climb(t, costs.__getitem__, 3)
    assert rungs == [1, 2, 1]
    rungs = _climb(t, costs.__getitem__, 10)
    assert rungs == [1] * 10
    assert t.skin == 1.25


def test_settles_on_the_cheapest_rung_of_a_valley():
    # a valley with its floor at rung -3, from either side
    for start in (1.0, 1.25 ** -6):
        t = _tuner(skin0=start)
        k0 = 0 if start == 1.0 else -6
        rungs = _climb(t, lambda k: 100 + 7 * (k + k0 + 3) ** 2, FORGET - 2)
        assert rungs[-1] + k0 == -3
        assert rungs[-5:] == [rungs[-1]] * 5


def test_ties():
    """A rung as dear as the one it came from is not dearer: onwards.  At a
    minimum, a neighbour as cheap as the rung does not move it; a dearer
    rung goes back to where it came from."""
    t = _tuner()
    assert _climb(t, lambda k: 100, 4) == [1, 2, 3, 4]
    t = _tuner()
    assert _climb(t, {0: 100, 1: 90, 2: 95}.__getitem__, 4) == [1, 2, 1, 1]
    assert _climb(t, lambda k: 95, 3) == [1, 1, 1]         # as dear as rung 2: stays
    assert _climb(t, lambda k: 96, 1) == [2]               # dearer than rung 2 (came from): back


@pytest.mark.parametrize("direction", [1, -1])
def test_respects_skin_min_and_skin_max(direction):
    # the ladder 1.25^k within [1.25^-2, 1.25^2]: a cost falling without end
    # in one direction runs to the end rung and stays there
    t = _tuner(skin0=1.0, skin_min=1.25 ** -2, skin_max=1.25 ** 2)
    rungs = _climb(t, lambda k: 1000 - 10 * direction * k, 12)
    assert rungs[-1] == 2 * direction
    assert rungs[-6:] == [2 * direction] * 6
    assert all(-2 <= k <= 2 for k in rungs)
    # skin_max below skin0 x 1.25: the only way is down
    t = _tuner(skin0=1.0, skin_min=0.5, skin_max=1.1)
    # (1.25^-3 = 0.512 >= 0.5 > 1.25^-4)
    assert _climb(t, lambda k: 100, 8) == [-1, -2, -3, -3, -3, -3, -3, -3]
    # the ladder ends at |k| = AUTO_RUNGS whatever skin_min / skin_max allow
    t = _tuner(skin0=1.0, skin_min=1e-30, skin_max=1e30)
    rungs = _climb(t, lambda k: 10_000 - 10 * k, 3 * RUNGS)
    assert rungs[-1] == RUNGS and max(rungs) == RUNGS


def test_forgets_the_other_rungs_every_forget_windows():
    t = _tuner()
    costs = lambda k: 100 + 10 * abs(k - 1)          # noqa: E731 - floor at rung 1
    rungs = _climb(t, costs, FORGET - 1)
    assert rungs[-10:] == [1] * 10
    assert t.windows == FORGET - 1
    assert t.cost(0) is not None and t.cost(2) is not None
    # the FORGET-th rated window: every other rung is forgotten before this
    # one's cost goes down, so the climb explores again (onwards, then back
    # on both sides) and returns to the floor
    rungs = _climb(t, costs, 1)
    assert t.windows == FORGET
    assert t.cost(1) == SKIN_CLIMB["cost_entry"] * 100 + SKIN_CLIMB["cost_build"]
    assert all(t.cost(k) is None for k in range(-RUNGS, RUNGS + 1) if k != 1)
    assert rungs[0] != 1
    rungs += _climb(t, costs, 8)
    assert rungs[-4:] == [1] * 4
    # without the forgetting it would have stayed: the next forget is FORGET windows on
    rungs = _climb(t, costs, FORGET - 1 - 8)
    assert rungs == [1] * (FORGET - 1 - 8)
    assert t.windows == 2 * FORGET - 1


def test_unrated_windows_move_nothing():
    t = _tuner()
    t.window(*_win(50))
    assert t.rung == 1 and t.windows == 1
    # no steps, or no builds: not rated, the rung stays
    assert t.window(10, 0, 0, 5) == 1.25 and t.window(10, 0, 3, 0) == 1.25
    assert t.windows == 1
    # skin0 = 0 (no skin to scale): never moves
    t = _tuner(skin0=0.0, skin_min=0.0)
    assert [t.window(*_win(100 - k)) for k in range(5)] == [0.0] * 5
    assert t.windows == 0
    # n = 0: nothing to rate
    t = SkinTuner(1.0, 0.1, 10.0, 0)
    assert [t.window(*_win(100 - k)) for k in range(5)] == [1.0] * 5
    with pytest.raises(ValueError):
        t.window(-1, 0, 1, 1)


def _reference(skin0, skin_min, skin_max, n, windows):
    """The rules of climb_window (its docstring) written out again in Python:
    the skins chosen after each window."""
    def ok(k):
        if abs(k) > RUNGS:
            return False
        sk = skin0 * 1.25 ** k
        return skin_min * (1.0 - 1e-12) <= sk <= skin_max * (1.0 + 1e-12)

    cost, rung, d, rated = {}, 0, 1, 0
    steps = builds = steps0 = builds0 = 0
    out = []
    for entries, work, nb, ns in windows:
        steps += ns
        builds += nb
        if ns > 0 and nb > 0 and builds0 > 0 and skin0 > 0.0 and n > 0:
            e = entries / (float(nb) * float(n))
            w = work / (float(nb) * float(n))
            c = (SKIN_CLIMB["cost_entry"] * e
                 + (SKIN_CLIMB["cost_visit"] * w + SKIN_CLIMB["cost_build"]) * (float(nb) / ns))
            rated += 1
            if rated % FORGET == 0:
                cost = {}
            cost[rung] = c
            k, nxt = rung, rung
            if ok(k - d) and k - d in cost and cost[k] > cost[k - d]:
                nxt = k - d
            elif ok(k + d) and k + d not in cost:
                nxt = k + d
            elif ok(k - d) and k - d not in cost:
                nxt = k - d
            else:
                for j in (-1, 1):
                    if ok(k + j) and cost[k + j] < cost[nxt]:
                        nxt = k + j
            if nxt != k:
                d = 1 if nxt > k else -1
                rung = nxt
        steps0, builds0 = steps, builds
        out.append(skin0 * 1.25 ** rung)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_matches_the_rules_on_random_counts(seed):
    """Random landscapes with noise, end rungs within reach, some windows
    without steps or builds: every decision is the reference's."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5000))
    skin0 = float(rng.uniform(0.05, 2.0))
    lo, hi = skin0 * 1.25 ** -rng.uniform(1.5, 6), skin0 * 1.25 ** rng.uniform(1.5, 6)
    floor = rng.uniform(-4, 4)
    t = SkinTuner(skin0, lo, hi, n)
    windows, skins = [], []
    for _ in range(3 * FORGET + 7):
        k = np.log(t.skin / skin0) / np.log(1.25)
        nb = int(rng.integers(0, 6)) if rng.random() < 0.1 else 4
        ns = int(rng.integers(0, 3)) if rng.random() < 0.05 else int(rng.integers(10, 200))
        entries = int(nb * n * (8 + (k - floor) ** 2 + rng.normal(0, 0.5) ** 2))
        work = int(nb * n * rng.uniform(10, 30))
        windows.append((entries, work, nb, ns))
        skins.append(t.window(*windows[-1]))
    assert skins == _reference(skin0, lo, hi, n, windows)
    assert all(lo * (1 - 1e-12) <= s <= hi * (1 + 1e-12) for s in skins)
    assert len(set(skins)) >= 2


def test_same_counts_same_skins():
    rng = np.random.default_rng(11)
    windows = [(int(rng.integers(0, 10**7)), int(rng.integers(0, 10**7)), 4,
                int(rng.integers(1, 300))) for _ in range(4 * FORGET)]
    runs = [SkinTuner(0.3, 0.05, 1.2, 10_000).skins(windows) for _ in range(3)]
    assert runs[0] == runs[1] == runs[2]
    assert len(set(runs[0])) >= 2
