"""scripts/baxter_continuation.py: the reachability search behind the Baxter circles' evidence."""

import importlib.util
from itertools import pairwise
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "baxter_continuation.py"


def _module():
    spec = importlib.util.spec_from_file_location("baxter_continuation", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_layer_the_search_keeps_is_on_target_clear_and_reachable():
    m = _module()
    search = m.Search("paper", step=0.2, branches=3, tries=2, seed=0)
    q = search.sample(1.0)
    t, layer, path = search.reach(q, 1.0, +1, 1.4)
    assert abs(t - 1.4) < 1e-9 and layer
    assert [round(s, 9) for s, _ in path] == [1.0, 1.2, 1.4] and path[0][1] is q
    for (_, a), (_, b) in pairwise(path):  # each step of the path within the joints' reach
        assert np.abs(b - a).max() <= search.vmax.max() * search.step + 1e-9
    for z in layer:
        s = search.k.state(z)
        assert np.linalg.norm(s.ee - search.target(t), axis=1).max() < 1e-4
        assert s.pair_distances().min() >= search.D - 1e-4
        assert np.all(z >= search.lo) and np.all(z <= search.hi)
        assert np.abs(z - q).max() <= 2 * search.vmax.max() * search.step + 1e-9  # two layers from q


def test_the_readings_swap_which_hand_tracks_x1d():
    m = _module()
    paper, current = m.references("paper"), m.references("current")
    assert np.allclose(paper(2.0), current(2.0)[::-1])
    assert np.allclose(current(0.0)[0], [0.25, 0.0, 1.0])  # x_1d(0) = [0.4 - 0.15, 0, 1]
