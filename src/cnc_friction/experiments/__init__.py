"""Experiments on the emulated machine: the calibration against Table 3 and the paper's runs."""


def versions() -> dict:
    """Return the versions a run's results are stamped with (its report, its calibration)."""
    import platform

    import numpy
    import scipy

    from .. import __version__
    return {'cnc_friction': __version__, 'python': platform.python_version(),
            'numpy': numpy.__version__, 'scipy': scipy.__version__,
            'platform': platform.platform()}
