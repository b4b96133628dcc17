"""The heading sensor's standard deviation the sea-acceptance bound uses, against the plant's own compass."""
import math

import numpy as np
import pytest

from cosim.studies.sea_acceptance import heading_std
from fmu_plant.sensors import CHANNELS, SensorChannel

HEADING = CHANNELS[0]


@pytest.mark.parametrize("bias_deg", [0.0, 0.5])
def test_heading_std_is_the_rms_error_of_the_simulated_compass(bias_deg):
    noise, quantum, bias = math.radians(0.1), math.radians(0.1), math.radians(bias_deg)
    settings = dict(noise=noise, bias=bias, drift=0.0, quantum=quantum, dropout=0.0, latency=0, period=0.0)
    channel = SensorChannel(HEADING, settings, np.random.default_rng(11))
    rng = np.random.default_rng(12)
    true = rng.uniform(-1.0, 1.0, 40000)           # headings spread over many resolution steps
    err = []
    for n, x in enumerate(true):
        channel.sample(n * 0.01, [x])
        err.append(float(channel.value[0]) - x)
    total, white = heading_std({"heading_noise": noise, "heading_bias": bias, "heading_quantum": quantum})
    assert math.sqrt(np.mean(np.square(err))) == pytest.approx(total, rel=0.02)
    assert np.std(err) == pytest.approx(white, rel=0.02)
    assert total >= white and (total == white) == (bias_deg == 0.0)
