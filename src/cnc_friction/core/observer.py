"""
Disturbance observer on the velocity loop, and the rule that sets its bandwidth.

Nominal model m_n dv/dt = K_F (i - d): the disturbance current d (friction, load) is the
difference between the current command and what the nominal model needs for the measured
acceleration. Filtered by Q(s) = g / (s + g) and written without a derivative:

    d_hat = LPF_g[ i + (m_n g / K_F) v ] - (m_n g / K_F) v

discretised with backward Euler, alpha = g Ts / (1 + g Ts), using the current of the
previous sample (the one that produced the measured velocity).
"""
from __future__ import annotations


class DisturbanceObserver:
    def __init__(self, bandwidth_rad_s: float, nominal_mass_kg: float,
                 force_constant_N_A: float, sample_period_s: float):
        self.bandwidth_rad_s = bandwidth_rad_s
        gt = bandwidth_rad_s * sample_period_s
        self.alpha = gt / (1.0 + gt)
        self.c = nominal_mass_kg * bandwidth_rad_s / force_constant_N_A
        self.reset()

    def reset(self, velocity_m_s: float = 0.0, current_A: float = 0.0) -> None:
        # Start in equilibrium: no disturbance estimated.
        self.y = current_A + self.c * velocity_m_s
        self.estimate_A = 0.0

    def update(self, previous_current_A: float, velocity_m_s: float) -> float:
        """Disturbance current estimate after the sample with ``velocity_m_s``."""
        cv = self.c * velocity_m_s
        self.y += self.alpha * (previous_current_A + cv - self.y)
        self.estimate_A = self.y - cv
        return self.estimate_A
