"""The learner's step computed ahead (choc.learning_thread): the same
numbers as the step computed in the sample, the lookups it answers, and
the laws it refuses."""

import numpy as np
import pytest

from chop_drake.configuration import load_config
from chop_drake.controllers.choc.prefetch import (
    LearnerPrefetch,
    applies,
    learner_rate,
)
from chop_drake.diagram import make_law
from chop_drake.simulation import build_checked, simulate
from chop_drake.systems.arms.registry import make_model

RNG = np.random.default_rng(5)


def _law(yaml):
    config = load_config(data=yaml)
    return make_law(config, make_model(config.robot))


def test_learner_rate_is_the_evaluations_learner_bit_for_bit():
    law = _law("robot: {name: panda}")
    n = law.n
    w = law.riccati_weights() * RNG.uniform(0.8, 1.2, law.num_weights)
    q = law.q_init + 1e-3
    step = law.evaluate(q, np.full(n, 0.01), law.q_init, np.zeros(n), w,
                        H=law.model.mass_matrix(q))
    wdot, residual = learner_rate(law, w)
    np.testing.assert_array_equal(wdot, step.wdot)
    assert residual == step.bellman[1]
    # An adapted input gain changes the step: it is an input of its own.
    Gc = law.model_input_gain(law.q_critic) * 1.1
    step_gc = law.evaluate(q, np.full(n, 0.01), law.q_init, np.zeros(n), w,
                           H=law.model.mass_matrix(q), Gc=Gc)
    np.testing.assert_array_equal(learner_rate(law, w, Gc)[0], step_gc.wdot)
    assert not np.array_equal(step_gc.wdot, step.wdot)


def test_take_answers_only_the_weights_it_was_given():
    law = _law("robot: {name: planar2}")
    w = law.riccati_weights()
    ahead = LearnerPrefetch(law)
    assert ahead.take(w) is None  # nothing submitted yet
    ahead.submit(w)
    w_later = w.copy()
    w[0] += 1.0  # the caller's array changes after the submit
    wdot, residual = ahead.take(w_later)
    np.testing.assert_array_equal(wdot, learner_rate(law, w_later)[0])
    assert ahead.take(w) is None and ahead.take(w_later, np.eye(2)) is None
    assert (ahead.hits, ahead.misses) == (1, 3)


def test_the_thread_chains_on_to_the_weights_the_sample_leaves():
    law = _law("robot: {name: planar2}")
    step = 0.01
    ahead = LearnerPrefetch(law, step)
    w = law.riccati_weights()
    ahead.submit(w)
    wdot, _ = ahead.take(w)
    # The sample's Euler update of the weights: the thread computes their
    # step without being handed them.
    w_next = w + step * wdot
    ahead.submit(w_next)  # in hand already: no job is handed over
    wdot_next, residual = ahead.take(w_next)
    np.testing.assert_array_equal(wdot_next, learner_rate(law, w_next)[0])
    assert residual == learner_rate(law, w_next)[1]
    assert ahead.handed == 1
    # Weights that are not the chain's are handed over.
    ahead.submit(w_next * 1.01)
    assert ahead.handed == 2


def test_a_step_that_fails_in_the_thread_is_a_miss_not_a_wait(monkeypatch):
    import threading

    from chop_drake.controllers.choc import prefetch

    law = _law("robot: {name: planar2}")
    w = law.riccati_weights()

    def fails(*args):
        raise FloatingPointError("the learner diverged")

    monkeypatch.setattr(prefetch, "learner_rate", fails)
    ahead = LearnerPrefetch(law, 0.01)
    ahead.submit(w)
    taken = []
    caller = threading.Thread(target=lambda: taken.append(ahead.take(w)))
    caller.start()
    caller.join(timeout=10.0)
    assert not caller.is_alive() and taken == [None]


def test_weights_their_own_next_ones_are_answered_not_chained_forever():
    """float32 weights at rest: the step w + T w_dot rounds back to w (on
    planar2 with the stm32 preset from about 2.5 s: |w| = 696, T |w_dot| =
    6e-6, below half an ulp). The chain then had w as its next job after
    every result, and take(w) waited for a chain that never ended (the
    run hung). Here the step is 0, so every weight is its own next one."""
    import threading

    law = _law("robot: {name: planar2}")
    w = law.riccati_weights()
    ahead = LearnerPrefetch(law, 0.0)
    taken = []

    def loop():
        for _ in range(20):  # twenty learner samples at rest
            ahead.submit(w)
            taken.append(ahead.take(w))

    caller = threading.Thread(target=loop, daemon=True)
    caller.start()
    caller.join(timeout=10.0)
    assert not caller.is_alive(), "take() waited for the chain forever"
    assert len(taken) == 20 and all(t is not None for t in taken)
    np.testing.assert_array_equal(taken[-1][0], learner_rate(law, w)[0])


@pytest.mark.parametrize("choc", [
    "{psi_star_dot: true}", "{critic_pose: current}", "{learning: paper}",
    "{learning: off}"])
def test_laws_whose_step_reads_more_than_the_weights_have_no_thread(choc):
    law = _law(f"robot: {{name: planar2}}\nchoc: {choc}")
    assert not applies(law)
    with pytest.raises(ValueError, match="more than the weights"):
        LearnerPrefetch(law)


def _zoh(extra=""):
    return load_config(data=(
        "robot: {name: planar2}\nvariant: zoh\nsample_period: 0.002\n"
        "duration: 1.0\nparameter_change: null\n" + extra))


def _step(handles):
    return handles.controller.systems["critic"].sampled_step


@pytest.mark.parametrize("period", [1, 3])
def test_closed_loop_is_the_same_with_and_without_the_thread(period):
    logs = {}
    for thread in (True, False):
        config = _zoh(f"choc: {{learning_period: {period}, "
                      f"learning_thread: {str(thread).lower()}}}\n")
        handles = build_checked(config, "test")
        result = simulate(config, handles=handles)
        assert result.status == "ok", result.reason
        logs[thread] = result.log
        ahead = _step(handles).prefetch
        if thread:
            # Every learner sample of the run but the first took the
            # thread's step; the step-cost estimate after the run times
            # the step without the thread.
            runs = int(round(1.0 / 0.002)) // period
            assert ahead.hits >= runs - 2 and ahead.misses <= 2
        else:
            assert ahead is None
    for key in ("delta", "tau_cmd", "weights", "bellman_error"):
        np.testing.assert_array_equal(logs[True][key], logs[False][key])


def test_the_fused_scorbot_step_and_the_adaptive_chop_have_no_thread():
    assert _step(build_checked(load_config(data="variant: zoh\n"),
                               "test")).prefetch is None
    adaptive = _zoh("adaptation: {kind: concurrent_learning}\n")
    assert _step(build_checked(adaptive, "test")).prefetch is None


def test_one_learner_thread_serves_every_diagram_of_the_process():
    import threading

    for _ in range(3):
        law = _law("robot: {name: planar2}")
        ahead = LearnerPrefetch(law)
        ahead.submit(law.riccati_weights())
        assert ahead.take(law.riccati_weights()) is not None
    names = [t.name for t in threading.enumerate()
             if t.name.startswith("choc-learner")]
    assert len(names) == 1


def test_a_copy_starts_without_the_pending_step():
    import copy

    law = _law("robot: {name: planar2}")
    w = law.riccati_weights()
    ahead = LearnerPrefetch(law)
    ahead.submit(w)
    twin = copy.copy(ahead)  # a pending Future (its lock) does not copy
    assert twin.take(w) is None and ahead.take(w) is not None
