"""The diagnosis's early stop (:class:`hybridsim.diagnosis.select.EarlyStop`) on closed-form least-squares problems.

The problems are small and written out here: a linear residual, and a residual whose point moves on a circle
(the fit's target at angle 0), beside a linear part and an unfittable floor.  On the circle the Gauss-Newton
model from angle ``t`` predicts the fall ``R^2 sin^2 t`` while the fall to the target is ``4 R^2 sin^2 (t / 2)``,
so far from the target it underestimates the fit without bound (their ratio is ``1 / cos^2 (t / 2)``).  Least
costs are from these closed forms, not from the code under test.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hybridsim.diagnosis.select import DECISIVE_DELTA_BIC, STOP_SAFETY, EarlyStop
from hybridsim.fitting.least_squares import solve

N_EFF = 100.0


class ClosedForm:
    """An objective as :func:`hybridsim.fitting.least_squares.solve` asks it, from a residual and its Jacobian."""

    def __init__(self, residual, jacobian):
        self._residual, self._jacobian = residual, jacobian
        self._last = (None, None, None)
        self.iterates = []  # every point whose Jacobian was asked for: the start and the accepted iterates

    def residual(self, vector):
        return self.evaluate(vector, with_jacobian=False)[0]

    def jacobian(self, vector):
        return self.evaluate(vector, with_jacobian=True)[1]

    def last_evaluation(self, vector):
        key, residual, jacobian = self._last
        return (residual, jacobian) if key == vector.tobytes() and jacobian is not None else None

    def evaluate(self, vector, *, with_jacobian):
        residual = self._residual(vector)
        jacobian = self._jacobian(vector) if with_jacobian else None
        if with_jacobian and not (self.iterates and np.array_equal(self.iterates[-1], vector)):
            self.iterates.append(vector.copy())
        self._last = (vector.tobytes(), residual, jacobian)
        return residual, jacobian


def circle_problem(line=3.0, radius=1.0, floor=0.5, size=40, seed=0):
    """``(residual, jacobian, closed_cost, closed_predicted_fall)`` of the line + circle + floor problem.

    Parameters ``(t1, t2)``: the line part is ``line - t1``, the circle's point is at angle ``t2`` (target 0).
    The cost is ``(line - t1)^2 + 4 R^2 sin^2 (t2 / 2) + floor``; the Gauss-Newton model's least cost, the
    bounds not binding, leaves ``floor`` plus the circle residual's radial part, so the predicted fall is
    ``(line - t1)^2 + R^2 sin^2 t2``.
    """
    basis = np.linalg.qr(np.random.default_rng(seed).standard_normal((size, 4)))[0].T

    def residual(v):
        return ((line - v[0]) * basis[0] + radius * (math.cos(v[1]) - 1.0) * basis[1]
                + radius * math.sin(v[1]) * basis[2] + math.sqrt(floor) * basis[3])

    def jacobian(v):
        return np.column_stack([-basis[0], radius * (-math.sin(v[1]) * basis[1] + math.cos(v[1]) * basis[2])])

    def cost(v):
        return (line - v[0]) ** 2 + 4.0 * radius ** 2 * math.sin(v[1] / 2.0) ** 2 + floor

    def predicted(v):
        return (line - v[0]) ** 2 + radius ** 2 * math.sin(v[1]) ** 2

    return residual, jacobian, cost, predicted


def current_for(threshold, columns=2):
    """A current model one parameter short of a candidate of ``columns``: the candidate passes the BIC rule below cost
    ``threshold``."""
    ssr = threshold / math.exp((-DECISIVE_DELTA_BIC - math.log(N_EFF)) / N_EFF)
    return SimpleNamespace(ssr=ssr, n_varying=columns - 1)


BOUNDS = (np.array([-10.0, -10.0]), np.array([10.0, 10.0]))
START = np.array([0.0, 3.0])


def test_a_fit_that_outruns_its_linear_predictions_is_not_stopped_and_passes():
    # the circle's target far from the start; decisive below cost 1.0, the fit's least cost is the floor, 0.5
    residual, jacobian, cost, predicted = circle_problem()
    threshold = 1.0
    unstopped = solve(ClosedForm(residual, jacobian), START, BOUNDS, max_nfev=100)
    assert unstopped.ssr == pytest.approx(0.5, abs=1e-9)  # the closed-form least cost: the full fit passes
    # the old rule, the cost to come taken as STOP_SAFETY times the prediction: replayed on the same iterates
    objective = ClosedForm(residual, jacobian)
    rule = EarlyStop(current_for(threshold), N_EFF)
    stopped = solve(objective, START, BOUNDS, max_nfev=100, stop=rule)
    plain = [cost(v) - STOP_SAFETY * predicted(v) for v in objective.iterates]
    first = next(i for i, bound in enumerate(plain) if bound > threshold)
    assert first >= 1, "the old rule would stop at an iterate after the start (it had no evidence at the start)"
    # it would have rejected this fit there; the fit had already outrun an earlier prediction, so it goes on, to
    # where it has settled with its decisive gain (a diagnosis judges its CV there and refits it in full)
    assert rule.reason != "cannot pass"
    assert stopped.ssr == pytest.approx(unstopped.ssr, abs=1e-6) and stopped.ssr < threshold
    outruns = [(cost(objective.iterates[i]) - cost(objective.iterates[first])) / predicted(objective.iterates[i])
               for i in range(first)]
    assert max(outruns) > 1.0  # a linear model cannot fall more than it predicts


def test_a_fit_that_cannot_pass_is_still_stopped_on_the_circle():
    # the same geometry with a small circle: the whole fit falls by at most 9 + 4 R^2 from the start, which
    # leaves 0.5 + ... above a threshold set below the least cost: stopping is right, and early
    residual, jacobian, cost, predicted = circle_problem(radius=0.05)
    threshold = 0.4  # below the floor: no fit of this problem passes
    objective = ClosedForm(residual, jacobian)
    rule = EarlyStop(current_for(threshold), N_EFF)
    stopped = solve(objective, START, BOUNDS, max_nfev=100, stop=rule)
    unstopped = solve(ClosedForm(residual, jacobian), START, BOUNDS, max_nfev=100)
    assert unstopped.ssr == pytest.approx(0.5, abs=1e-9) and unstopped.ssr > threshold
    assert stopped.stopped_early and rule.reason == "cannot pass"
    assert stopped.nfev < unstopped.nfev


def test_on_a_linear_problem_the_rule_is_the_plain_safety_fold_one():
    # a linear residual: no fit falls below its least cost, so the fall over the predicted fall is at most 1 and
    # the stop comes exactly where the plain bound S - STOP_SAFETY (S - S_min) would put it (the speed is kept)
    rng = np.random.default_rng(4)
    matrix = rng.standard_normal((60, 3)) * np.array([1.0, 10.0, 100.0])  # badly scaled: trf takes several steps
    target = rng.standard_normal(60)
    least = float(target @ target - target @ matrix @ np.linalg.lstsq(matrix, target, rcond=None)[0])

    def residual(v):
        return matrix @ v - target

    bounds = (np.full(3, -1e3), np.full(3, 1e3))
    full = solve(ClosedForm(residual, lambda v: matrix), np.full(3, 5.0), bounds, max_nfev=100)
    assert full.ssr == pytest.approx(least, rel=1e-9)  # the bounds do not bind
    for threshold in (0.5 * least, 0.999 * least, 1.02 * least, 1.2 * least):
        rule = EarlyStop(current_for(threshold, columns=3), N_EFF, settle=False)
        stopped = solve(ClosedForm(residual, lambda v: matrix), np.full(3, 5.0), bounds, max_nfev=100, stop=rule)
        assert rule.outrun <= 1.0 + 1e-9
        for seen, predicted in rule.iterates:  # the Gauss-Newton model of a linear residual is exact
            assert predicted == pytest.approx(seen - least, rel=1e-7, abs=1e-9 * least)
        plain = [seen - STOP_SAFETY * (seen - least) for seen, _ in rule.iterates]
        expected = next((i for i, bound in enumerate(plain) if bound > threshold), None)
        if expected is None:
            assert not stopped.stopped_early and threshold > 0.999 * least
        else:  # stopped where the plain rule stops, not an iterate later
            assert stopped.stopped_early and expected == len(rule.iterates) - 1
        if threshold == 0.5 * least:
            assert stopped.stopped_early  # nothing passes below the least cost: stopped, and before convergence
            assert len(rule.iterates) < 4


def test_a_fall_where_nothing_was_predicted_disarms_the_rule():
    # iterates fed by hand: a zero Jacobian predicts no fall at all, yet the next iterate is lower by a fall that
    # moves the BIC: the local model is no guide, and the rule never stops this fit again
    current = SimpleNamespace(ssr=1.0, n_varying=1)
    rule = EarlyStop(current, N_EFF)
    direction = np.zeros(100)
    direction[0] = 1.0
    free = (np.full(1, -1.0), np.full(1, 1.0))
    flat = np.zeros((100, 1))
    assert rule(direction, flat, free) and rule.reason == "cannot pass"  # at the start there is no evidence
    rule = EarlyStop(current, N_EFF)
    rule.iterates.append((1.0, 0.0))  # an earlier iterate of cost 1 whose model predicted nothing
    assert not rule(0.95 * direction, flat, free) and math.isinf(rule.outrun)
    # a fall too small to matter (BIC by less than 1) is not evidence: the rule still stops
    rule = EarlyStop(current, N_EFF)
    rule.iterates.append((1.0, 0.0))
    assert rule(0.9999 * direction, flat, free) and rule.outrun == 0.0


def spiral_problem(floor=0.05, size=30, seed=1):
    """``(residual, jacobian, cost, predicted_fall)`` of a point on the spiral of radius ``1 / (1 + t)`` (target: its
    centre) beside an unfittable floor.

    Cost ``rho^2 + floor``; the Gauss-Newton model from ``t`` predicts the fall ``rho^2 / (1 + (1 + t)^2)`` (the
    residual's part along the tangent), a share that shrinks along the spiral, so a fit crawls down a valley whose
    floor recedes at every step.
    """
    basis = np.linalg.qr(np.random.default_rng(seed).standard_normal((size, 3)))[0].T

    def residual(v):
        rho = 1.0 / (1.0 + v[0])
        return rho * (math.cos(v[0]) * basis[0] + math.sin(v[0]) * basis[1]) + math.sqrt(floor) * basis[2]

    def jacobian(v):
        t = v[0]
        rho = 1.0 / (1.0 + t)
        return np.column_stack([(-rho * rho * math.cos(t) - rho * math.sin(t)) * basis[0]
                                + (-rho * rho * math.sin(t) + rho * math.cos(t)) * basis[1]])

    def cost(v):
        return 1.0 / (1.0 + v[0]) ** 2 + floor

    def predicted(v):
        return 1.0 / (1.0 + v[0]) ** 2 / (1.0 + (1.0 + v[0]) ** 2)

    return residual, jacobian, cost, predicted


def test_a_fit_crawling_down_a_receding_valley_is_not_stopped():
    # the old rule's bound S - 10 P rises along the spiral to 0.0763 (t near 3.3) while the fit goes on to the floor
    residual, jacobian, cost, predicted = spiral_problem()
    bounds = (np.array([-0.5]), np.array([100.0]))
    threshold = 0.07  # decisive below; the least cost is the floor, 0.05
    objective = ClosedForm(residual, jacobian)
    rule = EarlyStop(current_for(threshold, columns=1), N_EFF)
    fitted = solve(objective, np.array([0.0]), bounds, max_nfev=60, stop=rule)
    plain = [cost(v) - STOP_SAFETY * predicted(v) for v in objective.iterates]
    assert max(plain) > threshold and plain[0] < threshold  # the old rule would have stopped it, after the start
    assert rule.reason != "cannot pass" and fitted.ssr < threshold  # it passes


def test_a_step_that_falls_more_than_predicted_is_no_place_to_stop(monkeypatch):
    # two iterates of the spiral fed by hand: from t = 2.6 half the Gauss-Newton step (closed form: the full step is
    # rho / (1 + rho^2)); the model predicted 3/4 of its fall for that step, the spiral falls more
    from hybridsim.diagnosis import select

    residual, jacobian, cost, predicted = spiral_problem()
    first = np.array([2.6])
    rho = 1.0 / (1.0 + first[0])
    second = first + 0.5 * rho / (1.0 + rho * rho)
    step_predicted = 0.75 * predicted(first)
    fall = cost(first) - cost(second)
    assert fall > select.STOP_STEP_TRUST * step_predicted  # closed form: the step outran its prediction
    outrun = fall / predicted(first)
    assert outrun < 1.0  # the fit has not outrun a whole prediction: the optimism stays tenfold
    bound_second = cost(second) - STOP_SAFETY * predicted(second)
    threshold = 0.5 * (cost(first) - STOP_SAFETY * predicted(first) + bound_second)
    assert cost(first) - STOP_SAFETY * predicted(first) < threshold < bound_second

    def fed(trust):
        monkeypatch.setattr(select, "STOP_STEP_TRUST", trust)
        rule = EarlyStop(current_for(threshold, columns=1), N_EFF)
        free = lambda v: (np.array([-0.5]) - v, np.array([100.0]) - v)  # noqa: E731
        return rule, [rule(residual(v), jacobian(v), free(v)) for v in (first, second)]

    rule, verdicts = fed(select.STOP_STEP_TRUST)
    assert verdicts == [False, False] and rule.step_outrun == pytest.approx(fall / step_predicted, rel=1e-6)
    # without the guard the plain tenfold bound at the second iterate rejects a fit whose least cost (0.05) passes
    rule, verdicts = fed(math.inf)
    assert verdicts == [False, True] and rule.reason == "cannot pass"
