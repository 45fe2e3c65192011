"""The capture's data residual: its rows against independent computations, its lookup against an exact
nearest-neighbour search (scipy's k-d tree), its gate."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from simglove.canonical import JOINT_NAMES
from simglove.errors import MappingError
from simglove.mapping.data_residual import DataResidual, FingerResidual
from simglove.mapping.perform import StreamingMapper
from simglove.mapping.performance import perform_take
from simglove.mapping.residual_lookup import ResidualLookup
from simglove.pipeline import glove_take


@pytest.fixture(scope="module")
def walk(walk_take_capture):
    return walk_take_capture


def _features(mapping, take) -> dict[str, np.ndarray]:
    """Each finger's feature rows for every frame of ``take``, computed here from the mapper's smoothed
    flex and the offsets (frames at 60 Hz: -24, -16, -8, -4, 0, +3, +5 from the pose's moment)."""
    blk = StreamingMapper(mapping).step_block(take.t, take.flex, take.wrist_pos, take.tracked)
    out = {}
    for i, f in enumerate(mapping.topology.fingers):
        x0, x1 = mapping.finger_domains[f]
        a = (blk.flex_smooth[:, i] - x0) / (x1 - x0)
        idx = np.clip(np.arange(len(a))[:, None] + np.array([-24, -16, -8, -4, 0, 3, 5]) - 5, 0, None)
        out[f] = a[idx]
    return out


def test_rows_are_the_base_minus_the_mapper_on_the_capture_take(walk) -> None:
    base, take, cap = walk
    plain = replace(cap.mapping, data_residual=None)
    perf = perform_take(plain, take)
    feats = _features(plain, take)
    tp = perf.t + float(take.t[0])
    for f, rows in cap.mapping.data_residual.fingers.items():
        sync = cap.sync[f]
        frames = np.flatnonzero((tp > sync.t_finger[0]) & (tp < sync.t_finger[-1]))
        assert rows.features.shape == (frames.size, 7) and rows.joints == cap.mapping.topology.joints_of(f)
        np.testing.assert_allclose(rows.features, feats[f][frames], atol=1e-5)  # stored to 5 decimals
        for c, j in enumerate(rows.joints):
            want = np.interp(sync.warp(tp[frames]), base.signals.t, base.signals.angle(j))
            np.testing.assert_allclose(rows.corrections[:, c],
                                       want - perf.poses[frames, 7 + JOINT_NAMES.index(j)], atol=1e-6)


def test_window_search_finds_the_nearest_rows(walk) -> None:
    """On another take's features, the rows the lookup finds are nearly the exact 8 nearest (k-d tree),
    never nearer (the distances are true), and a row looked up finds itself."""
    base, _take, cap = walk
    other = glove_take("virtual:mimic-walk", base=base, seed=3)
    look = ResidualLookup(cap.mapping.data_residual, list(cap.mapping.topology.fingers),
                          cap.mapping.finger_domains, 60.0, 5)
    t = look.t
    q = _features(cap.mapping, other)
    queries = np.stack([q[f][200:1400] for f in cap.mapping.topology.fingers], axis=1).transpose(2, 1, 0)
    cols, dist = t.search(queries)  # (k, M, S)
    for s, f in enumerate(cap.mapping.topology.fingers):
        rows = cap.mapping.data_residual.fingers[f].features
        exact, _ = cKDTree(rows).query(queries[:, s].T, k=8)
        found = np.sort(dist[:, :, s].T, axis=1)
        np.testing.assert_allclose(found, np.sqrt(((t.tab[:, cols[:, :, s]] - queries[:, s][:, None]) ** 2)
                                                   .sum(axis=0)).T[np.arange(found.shape[0])[:, None],
                                                                   np.argsort(dist[:, :, s].T, axis=1)])
        assert np.all(found >= exact - 1e-12)  # nothing nearer than the nearest
        # Measured: the nearest row itself for 75-85 % of the queries, the 8 on average 10 % farther than
        # the exact 8 (rows a frame or two off in phase in other cycles lie outside the angle window).
        assert np.isclose(found[:, 0], exact[:, 0]).mean() > 0.6
        assert np.mean(found.mean(axis=1) / exact.mean(axis=1)) < 1.2
    n = min(r.features.shape[0] for r in cap.mapping.data_residual.fingers.values())
    mine = np.stack([cap.mapping.data_residual.fingers[f].features[:n] for f in cap.mapping.topology.fingers],
                    axis=1).transpose(2, 1, 0)
    _, d0 = t.search(mine)
    assert np.all(d0.min(axis=0) == 0.0)


def test_far_features_get_no_correction(walk) -> None:
    _base, _take, cap = walk
    m = cap.mapping
    look = ResidualLookup(m.data_residual, list(m.topology.fingers), m.finger_domains, 60.0, 5)
    hinges = np.zeros((40, len(JOINT_NAMES)))
    look.apply([[1.0] * 40 for _ in m.topology.fingers], hinges)  # a fist: flex far above the domain
    assert np.all(hinges == 0.0)
    near = ResidualLookup(m.data_residual, list(m.topology.fingers), m.finger_domains, 60.0, 5)
    lo, hi = m.finger_domains["index"]
    x = [(lo + (hi - lo) * (0.5 + 0.4 * np.sin(np.arange(40) / 6))).tolist() for _ in m.topology.fingers]
    near.apply(x, hinges)
    assert np.any(hinges != 0.0)


def test_rows_validate() -> None:
    with pytest.raises(MappingError, match="corrections"):
        FingerResidual(("left_knee",), np.zeros((40, 7)), np.zeros((40, 2)))
    with pytest.raises(MappingError, match="finite"):
        FingerResidual(("left_knee",), np.full((40, 7), np.nan), np.zeros((40, 1)))
    with pytest.raises(MappingError, match="at least 32"):  # fewer rows than a search's window
        FingerResidual(("left_knee",), np.zeros((10, 7)), np.zeros((10, 1)))
    with pytest.raises(MappingError, match="distinct"):
        FingerResidual(("left_knee", "left_knee"), np.zeros((40, 7)), np.zeros((40, 2)))
    ok = FingerResidual(("left_knee",), np.zeros((40, 7)), np.zeros((40, 1)))
    for kwargs, match in (({"offsets_s": (0.0, 0.1)}, "features per row"), ({"gate": (0.4, 0.4)}, "gate"),
                          ({"gate": (0.2, np.inf)}, "finite"), ({"k": 100}, "k must be"),
                          ({"offsets_s": (0.0,)}, "at least 2"), ({"rate_hz": 0.0}, "rate_hz")):
        with pytest.raises(MappingError, match=match):
            DataResidual({"index": ok}, **kwargs)


def test_a_file_offsets_s_of_strings_is_named(walk) -> None:
    """A hand-edited mapping's ``offsets_s`` of strings ("0.1") used to be read as numbers."""
    d = walk[2].mapping.data_residual.to_dict()
    DataResidual.from_dict(d)  # as saved
    d["offsets_s"] = [str(o) for o in d["offsets_s"]]
    with pytest.raises(MappingError, match="offsets_s must be a list of numbers"):
        DataResidual.from_dict(d)
