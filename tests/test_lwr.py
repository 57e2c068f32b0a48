"""Generalisation by locally weighted regression (skills.learning.lwr, seed 001 eqs. 13-17).

A toy store of three strategies with 2-D contexts c1 = (0, 0), c2 = (1, 0), c3 = (0, 3), each a
fitted corrective motion (different start offsets, durations and turns).
"""

from __future__ import annotations

import numpy as np
import pytest

from skills.learning import quaternion as quat
from skills.learning.dmp import CartesianDmp
from skills.learning.lwr import LwrError, StrategyTable, generalise, tricube
from skills.learning.store import Demonstration, SqliteStore, Strategy
from tests.corrective_motion import angle_between, corrective_motion

CONTEXTS = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 3.0]])


@pytest.fixture(scope="module")
def store() -> list[CartesianDmp]:
    return [
        CartesianDmp.fit(corrective_motion(duration=1.5, offset=(0.0, 0.0, 0.0), turn_deg=10.0)),
        CartesianDmp.fit(corrective_motion(duration=2.0, offset=(0.0, 0.006, 0.0), turn_deg=20.0)),
        CartesianDmp.fit(corrective_motion(duration=1.2, offset=(0.0, -0.02, 0.0), turn_deg=-5.0)),
    ]


def test_tricube_weights_by_hand() -> None:
    # query (0.25, 0), h = 2: distances 0.25, 0.75 and sqrt(9.0625) > 2
    table_k = tricube(np.linalg.norm(CONTEXTS - [0.25, 0.0], axis=1), 2.0)
    np.testing.assert_allclose(table_k, [(511 / 512) ** 3, (485 / 512) ** 3, 0.0], rtol=1e-15)
    assert tricube(np.array([2.0]), 2.0)[0] == 0.0  # on the radius: weight 0


def test_goals_and_tau_are_the_kernel_weighted_means(store) -> None:
    k1, k2 = (511 / 512) ** 3, (485 / 512) ** 3
    g = generalise(CONTEXTS, store, np.array([0.25, 0.0]), h=2.0)
    assert g is not None
    assert list(g.neighbours) == [0, 1]
    np.testing.assert_allclose(g.kernel_weights, [k1, k2], rtol=1e-15)
    assert g.total_weight == pytest.approx(k1 + k2, rel=1e-15)
    assert g.tau0 == pytest.approx((k1 * 1.5 + k2 * 2.0) / (k1 + k2), rel=1e-12)          # eq. 15
    expected_gp = (k1 * store[0].goal_position + k2 * store[1].goal_position) / (k1 + k2)
    np.testing.assert_allclose(g.goal_position, expected_gp, rtol=1e-12)                  # eq. 16
    mean = k1 * store[0].goal_orientation + k2 * store[1].goal_orientation               # eq. 17
    np.testing.assert_allclose(g.goal_orientation, mean / np.linalg.norm(mean), rtol=1e-12)


def test_the_forcing_weights_solve_the_weighted_least_squares_of_eq_13(store) -> None:
    # the stacked form of eq. 13: rows sqrt(K_i) X_i against sqrt(K_i) [P_i, Q_i], built here
    # from each demonstration's terms with the generalised goals, solved by lstsq
    g = generalise(CONTEXTS, store, np.array([0.25, 0.0]), h=2.0)
    assert g is not None
    az, bz = store[0].alpha_z, store[0].beta_z
    rows, targets = [], []
    for i, k in zip(g.neighbours, g.kernel_weights, strict=True):
        t = store[i].regression_terms()
        p_tilde = t.fp - az * bz * g.goal_position
        q_tilde = t.fo - az * bz * quat.rotvec(quat.mul(g.goal_orientation, quat.conj(t.q)))
        rows.append(np.sqrt(k) * t.x)
        targets.append(np.sqrt(k) * np.hstack((p_tilde, q_tilde)))
    w, *_ = np.linalg.lstsq(np.vstack(rows), np.vstack(targets), rcond=None)
    np.testing.assert_allclose(g.weights_position, w[:, :3].T, rtol=1e-7, atol=1e-7 * np.abs(w).max())
    np.testing.assert_allclose(g.weights_orientation, w[:, 3:].T, rtol=1e-7, atol=1e-7 * np.abs(w).max())


def test_a_query_alone_with_one_strategy_returns_that_strategy(store) -> None:
    g = generalise(CONTEXTS, store, CONTEXTS[2], h=1.0)
    assert g is not None and list(g.neighbours) == [2]
    assert g.kernel_weights[0] == 1.0
    s = store[2]
    assert g.tau0 == pytest.approx(s.tau0, rel=1e-14)
    np.testing.assert_allclose(g.goal_position, s.goal_position, rtol=1e-14)
    np.testing.assert_allclose(g.goal_orientation, s.goal_orientation, rtol=1e-14)
    scale = np.abs(s.weights_position).max()
    np.testing.assert_allclose(g.weights_position, s.weights_position, atol=1e-8 * scale)
    np.testing.assert_allclose(g.weights_orientation, s.weights_orientation, atol=1e-8 * np.abs(s.weights_orientation).max())
    # and it moves as the stored one does
    a, b = g.dmp(s.start_position, s.start_orientation).reproduce(), s.reproduce()
    assert np.abs(a.positions - b.positions).max() < 1e-6


def test_no_strategy_within_h_gives_none(store) -> None:
    assert generalise(CONTEXTS, store, np.array([5.0, 5.0]), h=1.0) is None
    assert generalise(CONTEXTS, store, np.array([0.0, 1.0]), h=1.0) is None  # exactly on the radius
    assert generalise(np.empty((0, 2)), [], np.array([0.0, 0.0]), h=1.0) is None


def test_a_total_weight_below_the_threshold_gives_none(store) -> None:
    query = np.array([0.0, 3.95])  # 0.95 h from c3 alone: K = (1 - 0.95^3)^3 = 0.0029
    g = generalise(CONTEXTS, store, query, h=1.0)
    assert g is not None and g.total_weight == pytest.approx((1 - 0.95**3) ** 3)
    assert generalise(CONTEXTS, store, query, h=1.0, min_total_weight=0.01) is None


def test_goal_orientation_is_normalised_and_sign_aligned() -> None:
    a = corrective_motion(turn_deg=10.0)
    b = corrective_motion(turn_deg=14.0)
    # the same orientations written as -q: one orientation, the opposite hemisphere
    b_neg = type(b)(b.times, b.positions, -np.asarray(b.quaternions))
    store = [CartesianDmp.fit(a), CartesianDmp.fit(b_neg)]
    assert store[0].goal_orientation @ store[1].goal_orientation < 0.0
    g = generalise(np.array([[0.0], [1.0]]), store, np.array([0.5]), h=2.0)
    assert g is not None
    assert np.linalg.norm(g.goal_orientation) == pytest.approx(1.0, abs=1e-15)
    # half-way between the two turns (12 degrees), about the same axis
    assert angle_between(g.goal_orientation, a.quaternions[-1]) == pytest.approx(np.deg2rad(2.0), abs=1e-4)
    assert angle_between(g.goal_orientation, b.quaternions[-1]) == pytest.approx(np.deg2rad(2.0), abs=1e-4)


def test_a_generalised_strategy_ends_between_its_neighbours() -> None:
    # seed 001 section VI in small: demonstrations 6 mm apart in y, the query half-way
    demos = [corrective_motion(offset=(0.0, y, 0.0)) for y in (0.0, 0.006)]
    store = [CartesianDmp.fit(d) for d in demos]
    g = generalise(np.array([[0.0], [6.0]]), store, np.array([3.0]), h=10.0)
    assert g is not None
    out = g.dmp().reproduce()
    middle = (demos[0].positions + demos[1].positions) / 2.0
    assert np.abs(out.positions - middle).max() < 0.25e-3


@pytest.mark.parametrize(("query", "h", "message"), [
    (np.array([0.0, 0.0, 0.0]), 1.0, "query: shape"),
    (np.array([np.nan, 0.0]), 1.0, "query: NaN"),
    (np.array([0.0, 0.0]), 0.0, "h: 0.0 must be a positive"),
    (np.array([0.0, 0.0]), float("inf"), "h: inf"),
])
def test_bad_queries_are_refused(store, query, h, message) -> None:
    table = StrategyTable(CONTEXTS, store)
    with pytest.raises(LwrError, match=message):
        table.generalise(query, h)


def test_bad_stores_are_refused(store) -> None:
    with pytest.raises(LwrError, match="strategies: 2 for 3 contexts"):
        StrategyTable(CONTEXTS, store[:2])
    with pytest.raises(LwrError, match="contexts: NaN or infinite value in row 1"):
        StrategyTable(np.array([[0.0, 0.0], [np.inf, 0.0], [1.0, 1.0]]), store)
    bare = CartesianDmp.from_arrays({k: v for k, v in store[0].to_arrays().items() if not k.startswith("demo_")})
    with pytest.raises(LwrError, match=r"strategies\[0\]: carries no demonstration"):
        StrategyTable(CONTEXTS[:1], [bare])
    other = CartesianDmp.fit(corrective_motion(), n_weights=12)
    with pytest.raises(LwrError, match=r"strategies\[1\]: n_weights"):
        StrategyTable(CONTEXTS[:2], [store[0], other])


def test_strategies_read_back_from_the_store_generalise_as_the_fitted_ones(tmp_path, store) -> None:
    # what the recovery loop does: near(..., demos=False), from_arrays, the table, a query
    with SqliteStore(tmp_path / "s.sqlite") as db:
        for c, dmp in zip(CONTEXTS, store, strict=True):
            demo = dmp.demo
            assert demo is not None
            db.add(Strategy.new(cell="cell", task="insert", context=c, labels=["y"], dmp=dmp.to_arrays(),
                                demo=Demonstration(demo.times, demo.positions, demo.quaternions), meta={}))
        near = db.near("cell", "insert", [0.25, 0.0], demos=False)
    back = [CartesianDmp.from_arrays(dict(n.strategy.dmp)) for n in near]
    contexts = np.array([n.strategy.context for n in near])
    g = StrategyTable(contexts, back).generalise(np.array([0.25, 0.0]), 2.0)
    ref = generalise(CONTEXTS, store, np.array([0.25, 0.0]), h=2.0)
    assert g is not None and ref is not None
    assert g.tau0 == pytest.approx(ref.tau0, rel=1e-14)
    np.testing.assert_allclose(g.goal_orientation, ref.goal_orientation, rtol=1e-15)
    np.testing.assert_allclose(g.weights_position, ref.weights_position, rtol=1e-9, atol=1e-9)
