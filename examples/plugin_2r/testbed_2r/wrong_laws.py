"""Wrong computed-torque laws: each fails a named check of the tracking exercise."""

from __future__ import annotations

import numpy as np

from testbed_2r.law import ComputedTorque


class NoBias(ComputedTorque):
    """Forgets c + g: the error dynamics gain a gravity term."""

    def __call__(self, model, data):
        """The reference torques less c + g."""
        tau = super().__call__(model, data)
        tau -= data.qfrc_bias
        return tau


class NoFeedforward(ComputedTorque):
    """Drops qddot_d: PD on the error plus compensation, lagging the reference."""

    def __call__(self, model, data):
        """The reference torques less M qddot_d."""
        tau = super().__call__(model, data)
        s = np.sin(self.w * data.time)
        tau += self._M @ (self.amplitude * self.w**2 * s)
        return tau


class SwappedGains(ComputedTorque):
    """Kp and Kd exchanged: another error dynamics, and another first acceleration."""

    def __init__(self, model, setup):
        super().__init__(model, setup)
        self.kp, self.kd = self.kd, self.kp
