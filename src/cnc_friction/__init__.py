"""cnc_friction: an open-CNC emulation with learned friction (quadrant glitch) compensation."""

__version__ = '0.1.0'
