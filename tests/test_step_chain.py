"""The sampled CHOC's one-call sample on a serial chain
(controllers/sampled/step_chain.py): held to the general sequencer run on
the plant's own dynamics calls (MultibodyModel.without_chain), sample by
sample over a closed loop, with and without the hardware options that
call the dynamics more than once; and the laws it leaves to the general
sequencer."""

import numpy as np
import pytest

from chop_drake.configuration import load_config
from chop_drake.controllers.sampled.step_chain import chain_unsupported
from chop_drake.diagram import make_law
from chop_drake.simulation import build_checked, simulate
from chop_drake.systems.arms.registry import make_model

PANDA = ("robot: {name: panda}\nvariant: zoh\nsample_period: 0.001\n"
         "duration: 0.06\nchoc: {learning_period: 3, learning_thread: "
         "false}\n")
# The options whose samples evaluate the dynamics at more than one point.
HARDWARE = {
    "ideal": "",
    "observer": "hardware: {velocity_observer: true}\n",
    "delay compensation": "hardware: {delay_samples: 1, "
                          "delay_compensation: true}\n",
}


def _recorded(yaml):
    config = load_config(data=yaml)
    handles = build_checked(config, "test")
    step = handles.controller.systems["critic"].sampled_step
    step.recording = []
    result = simulate(config, handles=handles)
    assert result.status == "ok", result.reason
    records = step.recording[:int(round(config.duration / 0.001))]
    step.recording = None
    return step, records


@pytest.mark.parametrize("hardware", list(HARDWARE))
def test_chain_sample_is_the_general_sequencer_on_the_plants_calls(hardware):
    step, records = _recorded(PANDA + HARDWARE[hardware])
    assert step.chain and not step.fused
    law = step.law
    chain_model = law.model
    chained = [step.run(state, inp) for state, inp, _ in records]
    # The same samples by the general sequencer on CalcMassMatrix and
    # CalcBiasTerm: nothing of the chain kernels is left in it.
    step.chain, law.model = False, chain_model.without_chain()
    try:
        general = [step.run(state, inp) for state, inp, _ in records]
    finally:
        step.chain, law.model = True, chain_model
    learner_samples = 0
    for (state, _, recorded), (x1, y1), (x2, y2) in zip(
            records, chained, general, strict=True):
        np.testing.assert_array_equal(y1, recorded)  # what the loop ran
        scale = np.abs(y2).max()
        np.testing.assert_allclose(y1, y2, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(x1, x2, rtol=0,
                                   atol=1e-9 * np.abs(x2).max())
        nw = law.num_weights
        learner_samples += not np.array_equal(x1[:nw], state[:nw])
    # The learner ran (every third sample) and moved the weights.
    assert learner_samples >= len(records) // 3 - 1


def test_the_thread_s_step_is_taken_by_the_chain_sample():
    config = load_config(data=PANDA.replace("learning_thread: false",
                                            "learning_thread: true"))
    handles = build_checked(config, "test")
    step = handles.controller.systems["critic"].sampled_step
    result = simulate(config, handles=handles)
    assert result.status == "ok" and step.chain
    runs = int(round(config.duration / 0.001)) // 3
    assert step.prefetch.hits >= runs - 2
    # The thread chained on by itself: the loop handed it weights once
    # (or again after a chain that idled out on a slow host).
    assert step.prefetch.handed <= 3


@pytest.mark.parametrize("yaml, dtype, reason", [
    ("robot: {name: panda}", np.float32, "float64"),
    ("robot: {name: panda}\nchoc: {fpsi: no_gravity}", np.float64, "fpsi"),
    ("robot: {name: scorbot}", np.float64, "not a serial chain"),
])
def test_laws_the_chain_sample_leaves_to_the_general_sequencer(yaml, dtype,
                                                               reason):
    config = load_config(data=yaml)
    law = make_law(config, make_model(config.robot), dtype=dtype)
    assert reason in chain_unsupported(law)


def test_an_adapted_input_gain_takes_the_general_sequencer():
    config = load_config(data="robot: {name: panda}")
    law = make_law(config, make_model(config.robot))
    assert chain_unsupported(law) is None
    gain = law.model_input_gain(law.q_critic)
    assert "adapted input gain" in chain_unsupported(law, Gc=gain)
