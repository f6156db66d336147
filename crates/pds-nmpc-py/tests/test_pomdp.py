"""pds_nmpc.System for POMDPs: a particle initial belief, measurement noise that depends on the
state, absorbing states, a value-to-go estimate for POMCPOW's leaves and the POMDP order (act,
then observe), on a numpy Light Dark (the POMCPOW paper's benchmark, small).
"""

import numpy as np
import pytest

import pds_nmpc

LIGHT, RADIUS, GAMMA = 10.0, 40.0, 0.95
MOVES = [-10.0, -1.0, 0.0, 1.0, 10.0]


def light_dark(**changes):
    """State (position, done); 0 stops (done = 1, absorbing); noise |s - 10| + 1e-4."""

    def transition(x, u):
        out = x.copy()
        moving = (x[:, 1] < 0.5) & (u[0] != 0.0)
        out[moving, 0] = np.clip(x[moving, 0] + u[0], -RADIUS, RADIUS)
        if u[0] == 0.0:
            out[:, 1] = 1.0
        return out

    def value(x, u, depth):
        live = x[:, 1] < 0.5
        if u[0] == 0.0:
            r = np.where(np.abs(x[:, 0]) < 0.5, 100.0, -100.0)
        else:
            r = np.full(len(x), -1.0)
        return np.where(live, GAMMA**depth * r, 0.0)

    def fully_observed(x, depth):
        # Moves to 0 with +-10 and +-1, then the stop (the Rust FullyObserved's, for this world).
        s = np.abs(np.round(x[:, 0]))
        n = np.minimum(s // 10 + s % 10, s // 10 + 1 + (10 - s % 10))
        v = -(1 - GAMMA**n) / (1 - GAMMA) + GAMMA**n * 100.0
        return np.where(x[:, 1] < 0.5, GAMMA**depth * v, 0.0)

    args = dict(
        transition=transition,
        process_noise=[0.0, 0.0],
        measurement=lambda x: x[:, :1].copy(),
        measurement_noise=[1e-8],
        measurement_std=lambda x: np.abs(x[:, :1] - LIGHT) + 1e-4,
        value=value,
        terminal_value=lambda x: np.zeros(len(x)),
        is_terminal=lambda x: x[:, 1] >= 0.5,
        value_to_go_estimate=fully_observed,
        inputs=[[u] for u in MOVES],
        initial_particles=[[float(s), 0.0] for s in range(-20, 21)],
        stage_bound=[100.0 * GAMMA**i for i in range(20)],
        terminal_bound=0.0,
        measures_start=False,
        name="light-dark-numpy",
    )
    args.update(changes)
    return pds_nmpc.System(**args)


POMCPOW = {"pomcpow.horizon": 12, "pomcpow.exploration": 90.0, "pomcpow.k_observation": 5.0,
           "pomcpow.alpha_observation": 1 / 15, "pomcpow.discount": GAMMA, "pomcpow.rollout": "value",
           "pomcpow.iterations": 300}


def test_a_particle_start_is_the_belief_and_the_truth_draws_from_it():
    ld = light_dark()
    assert ld.initial_particles.shape == (41, 2) and np.allclose(ld.initial_weights, 1 / 41)
    assert np.allclose(ld.initial_mean, [0.0, 0.0]) and ld.initial_cov[0, 0] == pytest.approx(140.0)
    starts = []

    def begin(x0):
        starts.append(x0.copy())
        return {}

    pds_nmpc.experiment(ld, begin=begin, step=lambda s, x, u, n: ("stopped", False) if u[0] == 0.0 else None,
                        record=lambda s: {"progress": 0.0, "failed": False}, max_steps=1, planners="det",
                        settings={"det.horizon": 2}, particles=50, runs=40)
    assert {(x[0] in range(-20, 21), x[1]) for x in starts} == {(True, 0.0)}
    assert len({x[0] for x in starts}) > 10  # drawn, not one state
    # All the weight on one state: every start is that state.
    weights = np.zeros(41)
    weights[35] = 1.0
    one = light_dark(initial_weights=weights)
    starts.clear()
    pds_nmpc.experiment(one, begin=begin, step=lambda s, x, u, n: None,
                        record=lambda s: {"progress": 0.0, "failed": False}, max_steps=1, planners="det",
                        settings={"det.horizon": 2}, particles=50, runs=5)
    assert [x[0] for x in starts] == [15.0] * 5


def test_the_ekf_updates_with_the_noise_at_its_mean():
    m0, p0, z = 4.0, 9.0, 7.0
    ld = light_dark(initial_particles=None, initial_mean=[m0, 0.0], initial_cov=[[p0, 0.0], [0.0, 0.0]])
    c = pds_nmpc.Controller(ld, "ekf", {"ekf.horizon": 2, "ekf.mc_samples": 5})
    c.observe([z])
    r = (abs(m0 - LIGHT) + 1e-4) ** 2  # the noise at the mean, not measurement_noise
    k = p0 / (p0 + r)
    assert c.mean()[0] == pytest.approx(m0 + k * (z - m0), abs=1e-9)
    assert c.covariance()[0, 0] == pytest.approx((1 - k) * p0, abs=1e-9)


def test_the_particle_filter_weighs_each_state_with_its_own_noise():
    # Two hypotheses, 12 and 2: at 12 the noise is 2, at 2 it is 8. A measurement of 12 makes
    # 12 exp(0.5 (10/8)^2) 8 / 2 times likelier than 2: its weight is 1 / (1 + odds^-1).
    ld = light_dark(initial_particles=[[12.0, 0.0], [2.0, 0.0]])
    c = pds_nmpc.Controller(ld, "det", {"det.horizon": 2}, particles=20000, seed=3)
    prior = c.mean()[0]
    c.observe([12.0])
    odds = np.exp(0.5 * (10.0 / 8.0) ** 2) * 8.0 / 2.0
    p12 = 1.0 / (1.0 + 1.0 / odds)
    # The posterior mean from the prior's draws (their share of 12 is f): f p / (f p + (1 - f) q).
    f = (prior - 2.0) / 10.0
    w12 = f * odds / (f * odds + (1 - f))
    assert c.mean()[0] == pytest.approx(2.0 + 10.0 * w12, abs=0.1), (c.mean(), p12)
    # The same sensor without measurement_std uses measurement_noise (1e-4 std): 2 is ruled out.
    flat = light_dark(initial_particles=[[12.0, 0.0], [2.0, 0.0]], measurement_std=None, measurement_noise=[4.0])
    c = pds_nmpc.Controller(flat, "det", {"det.horizon": 2}, particles=20000, seed=3)
    c.observe([12.0])
    w12_flat = f * np.exp(0.5 * (10.0 / 2.0) ** 2) / (f * np.exp(0.5 * (10.0 / 2.0) ** 2) + (1 - f))
    assert c.mean()[0] == pytest.approx(2.0 + 10.0 * w12_flat, abs=0.1)


def test_terminal_states_cut_the_search_and_end_the_simulations():
    located = light_dark(initial_particles=[[0.0, 0.0]])
    settings = {"det.horizon": 4}
    with_terminal = pds_nmpc.Controller(located, "det", settings, particles=10, seed=1).decide()
    without = pds_nmpc.Controller(light_dark(initial_particles=[[0.0, 0.0]], is_terminal=None), "det", settings,
                                  particles=10, seed=1).decide()
    # Stopping at 0 now is the best either way; below the stop the search expands nothing.
    assert with_terminal.index == without.index == 2
    assert with_terminal.value == pytest.approx(without.value, abs=1e-9) == pytest.approx(100.0)
    assert with_terminal.stats["nodes_expanded"] < without.stats["nodes_expanded"]
    assert located.callback_stats()["is_terminal"][0] > 0


def test_pomcpow_leaves_take_the_value_to_go_estimate():
    ld = light_dark(initial_particles=[[3.0, 0.0]])
    d = pds_nmpc.Controller(ld, "pomcpow", POMCPOW, particles=20, seed=2).decide()
    assert d.index == 1  # at 3, known: -1 three times, then stop
    assert ld.callback_stats()["value_to_go_estimate"][0] > 0
    no_estimate = light_dark(initial_particles=[[3.0, 0.0]], value_to_go_estimate=None)
    with pytest.raises(ValueError, match="rollout"):
        pds_nmpc.Controller(no_estimate, "pomcpow", POMCPOW, particles=20, seed=2).decide()


def test_the_pomdp_order_acts_before_it_measures():
    calls = {}

    def counting(order):
        def measurement(x):
            calls[order] = calls.get(order, 0) + 1
            return x[:, :1].copy()

        return measurement

    for order in (True, False):
        ld = light_dark(measurement=counting(order), measures_start=order, initial_particles=[[5.0, 0.0]])
        calls[order] = 0  # the constructor's probe
        pds_nmpc.experiment(ld, begin=lambda x0: {}, step=lambda s, x, u, n: None,
                            record=lambda s: {"progress": 0.0, "failed": False}, max_steps=1, planners="det",
                            settings={"det.horizon": 2}, particles=10, runs=3)
    # One measurement of the start per run (and its filter update) only in the default order.
    assert calls[True] > calls[False]


def test_light_dark_in_numpy_plans_to_look_and_stops_at_zero():
    ld = light_dark()
    result = pds_nmpc.experiment(
        ld, begin=lambda x0: {"ret": 0.0, "k": 0},
        step=lambda s, x, u, n: _step(s, x, u),
        record=lambda s: {"progress": s["ret"], "failed": s.get("wrong", False)},
        max_steps=40, planners=("pomcpow",), settings=POMCPOW, particles=2000, runs=6, seed=4)
    returns = [r["progress"] for r in result["runs"]]
    wrong = [r["failed"] for r in result["runs"]]
    # Open loop, a planner never stops (-18.5 at 40 steps) or stops blind (-100 mostly).
    assert sum(returns) / len(returns) > 0.0, returns
    assert wrong.count(True) <= 1, wrong


def _step(s, x, u):
    stop = u[0] == 0.0
    s["ret"] += GAMMA ** s["k"] * ((100.0 if abs(x[0]) < 0.5 else -100.0) if stop else -1.0)
    s["k"] += 1
    if stop:
        s["wrong"] = abs(x[0]) >= 0.5
        return ("stopped", s["wrong"])
    return None


def test_bad_pomdp_arguments_name_what_is_wrong():
    with pytest.raises(ValueError, match="not both"):
        light_dark(initial_mean=[0.0, 0.0], initial_cov=[1.0, 0.0])
    with pytest.raises(ValueError, match="initial_weights must have shape"):
        light_dark(initial_weights=[1.0, 2.0])
    with pytest.raises(ValueError, match="positive sum"):
        light_dark(initial_weights=np.zeros(41))
    with pytest.raises(ValueError, match="initial_particles must be a non-empty array"):
        light_dark(initial_particles=[1.0, 2.0])
    with pytest.raises(ValueError, match="belongs to initial_particles"):
        light_dark(initial_particles=None, initial_weights=[1.0], initial_mean=[0.0, 0.0], initial_cov=[1.0, 0.0])
    with pytest.raises(TypeError, match="initial_mean must be an array"):
        light_dark(initial_particles=None)
    with pytest.raises(TypeError, match="measures_start must be a bool"):
        light_dark(measures_start=1)
    with pytest.raises(TypeError, match="is_terminal must be a callable"):
        light_dark(is_terminal=3)
    bad_std = light_dark(measurement_std=lambda x: np.zeros((len(x), 1)), initial_particles=[[1.0, 0.0]])
    c = pds_nmpc.Controller(bad_std, "det", {"det.horizon": 2}, particles=5)
    with pytest.raises(ValueError, match="measurement_std returned 0.*must be positive"):
        c.observe([1.0])
    bad_terminal = light_dark(is_terminal=lambda x: np.zeros(len(x)), initial_particles=[[1.0, 0.0]])
    with pytest.raises(ValueError, match="is_terminal returned an array of dtype float64.*bool array"):
        pds_nmpc.Controller(bad_terminal, "pds", {"pds.schedule": [2, 1]}, particles=5).decide()


LOOKING = {"pds.schedule": [10, 6, 4], "pds.branching": {"depths": 2, "measurements": 3}, "pds.leaf": "estimate"}


def test_pds_plans_to_look_with_the_estimate_at_its_leaves_and_explains_its_branches():
    # The fully observed value is at most 100 (a stop at 0 now) at any depth.
    ld = light_dark(estimate_bound=100.0)
    c = pds_nmpc.Controller(ld, "pds", LOOKING, particles=200, seed=3)
    d = c.decide()
    e = c.explain()
    assert e["input_values"][d.index] == pytest.approx(d.value, abs=1e-9)
    assert max(e["input_values"]) == pytest.approx(d.value, abs=1e-9)
    assert [b["depth"] for b in e["branches"]] == [1, 2]
    for b in e["branches"]:
        assert 1 <= len(b["branches"]) <= 3
        assert sum(x["probability"] for x in b["branches"]) == pytest.approx(1.0)
        assert b["branches"][b["followed"]]["input"] == d.plan[b["depth"]]
        for x in b["branches"]:
            assert x["measurement"].shape == (1,) and x["points"].shape[1] == 2
            assert x["weights"].sum() == pytest.approx(1.0)
    assert ld.callback_stats()["value_to_go_estimate"][0] > 0
    # The leaf changes the objective; an open-loop planner explains no branches.
    terminal = pds_nmpc.Controller(ld, "pds", {k: v for k, v in LOOKING.items() if k != "pds.leaf"}, particles=200,
                                   seed=3)
    assert terminal.decide().value != pytest.approx(d.value)
    open_loop = pds_nmpc.Controller(ld, "pds", {"pds.schedule": [10, 6, 4]}, particles=200, seed=3)
    open_loop.decide()
    assert open_loop.explain()["branches"] == []


def test_the_estimate_at_the_leaves_needs_its_bound_and_a_wrong_one_is_named():
    with pytest.raises(ValueError, match=r'settings\["pds.leaf"\] = "estimate" needs .*estimate_bound'):
        pds_nmpc.Controller(light_dark(), "pds", LOOKING, particles=50)
    with pytest.raises(ValueError, match="estimate_bound bounds value_to_go_estimate, which is not given"):
        light_dark(value_to_go_estimate=None, estimate_bound=1.0)
    with pytest.raises(ValueError, match="invalid value for settings: pds.leaf.*estimate_bound"):
        pds_nmpc.experiment(light_dark(), begin=lambda x0: {}, step=lambda s, x, u, n: None,
                            record=lambda s: {"progress": 0.0, "failed": False}, max_steps=1, planners="pds",
                            settings=LOOKING, particles=10, runs=1)
    # Near 0 the estimate is close to 100: a bound of 1 is broken at the horizon.
    low = light_dark(estimate_bound=1.0, initial_particles=[[float(s), 0.0] for s in range(-3, 4)])
    with pytest.raises(ValueError, match="value_to_go_estimate at the horizon .*estimate_bound must be an upper bound"):
        pds_nmpc.Controller(low, "pds", LOOKING, particles=50, seed=1).decide()


def spread_penalised(points, weights, depth):
    """A belief estimate: the mean fully observed value minus 5 per unit of spread."""
    x = points[:, 0]
    mean = float(weights @ x)
    spread = float(np.sqrt(weights @ (x - mean) ** 2))
    s = abs(round(mean))
    n = min(s // 10 + s % 10, s // 10 + 1 + (10 - s % 10))
    v = -(1 - GAMMA**n) / (1 - GAMMA) + GAMMA**n * 100.0
    return GAMMA**depth * (v - 5.0 * spread)


def test_the_belief_leaf_values_whole_beliefs_and_falls_back_to_the_estimate():
    believing = {**LOOKING, "pds.leaf": "belief"}
    start = [[float(s), 0.0] for s in range(-6, 7)]
    ld = light_dark(estimate_bound=100.0, belief_value_to_go_estimate=spread_penalised, initial_particles=start)
    d = pds_nmpc.Controller(ld, "pds", believing, particles=200, seed=3).decide()
    calls, _ = ld.callback_stats()["belief_value_to_go_estimate"]
    assert calls > 0
    estimate = pds_nmpc.Controller(ld, "pds", LOOKING, particles=200, seed=3).decide()
    assert d.value != pytest.approx(estimate.value)
    assert ld.callback_stats()["belief_value_to_go_estimate"][0] == calls  # "estimate" does not ask it
    # Without the callable, "belief" is "estimate", to the bit.
    plain = light_dark(estimate_bound=100.0, initial_particles=start)
    a = pds_nmpc.Controller(plain, "pds", believing, particles=200, seed=3).decide()
    b = pds_nmpc.Controller(plain, "pds", LOOKING, particles=200, seed=3).decide()
    assert (a.index, a.value, list(a.plan)) == (b.index, b.value, list(b.plan))


def test_a_belief_estimate_is_checked_and_named():
    with pytest.raises(ValueError, match="belief_value_to_go_estimate needs value_to_go_estimate"):
        light_dark(value_to_go_estimate=None, belief_value_to_go_estimate=spread_penalised)
    with pytest.raises(ValueError, match=r'settings\["pds.leaf"\] = "belief" needs .*estimate_bound'):
        pds_nmpc.Controller(light_dark(belief_value_to_go_estimate=spread_penalised), "pds",
                            {**LOOKING, "pds.leaf": "belief"}, particles=50)
    start = [[float(s), 0.0] for s in range(-3, 4)]
    for bad, message in [(lambda p, w, d: "high", "belief_value_to_go_estimate returned a str; expected a float"),
                         (lambda p, w, d: float("nan"), "belief_value_to_go_estimate returned a non-finite value")]:
        ld = light_dark(estimate_bound=100.0, belief_value_to_go_estimate=bad, initial_particles=start)
        with pytest.raises(ValueError, match=message):
            pds_nmpc.Controller(ld, "pds", {**LOOKING, "pds.leaf": "belief"}, particles=50, seed=1).decide()
    # Above the bound: named as the belief leaf's.
    ld = light_dark(estimate_bound=1.0, belief_value_to_go_estimate=lambda p, w, d: 50.0, initial_particles=start)
    with pytest.raises(ValueError, match="belief_value_to_go_estimate over all beliefs"):
        pds_nmpc.Controller(ld, "pds", {**LOOKING, "pds.leaf": "belief"}, particles=50, seed=1).decide()
