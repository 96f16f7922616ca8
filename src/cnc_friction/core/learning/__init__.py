"""
Pulse characteristic parameter learning (paper Sections 3 and 4, Figure 6).

Pure algorithms in ask/tell form: a Learner asks for a Trial (one learning motion at one
reverse acceleration, a pulse or none per channel), is told its TrialResult, and at the end
hands back LearnedFunctions (per channel an optimal pulse duration function and a GRNN optimal
pulse amplitude function, with the learning points). Reconstruction of the lost equations:
docs/method-learning.md.
"""
from .learner import Learner
from .monitor import MonitoringSettings, OnlineMonitor
from .progress import LearningProgress
from .search import bracket_search, profile_search, SearchOutcome, window_sweep
from .settings import expand_accelerations, LEARNERS, LearningSettings, trial_count_estimate
from .types import (Channel, channel_key, ChannelFunctions, ChannelResult, default_channels,
                    LearnedFunctions, LearningError, parse_channel_key,
                    PulseSetting, STAGES, Trial, TrialResult)

__all__ = [
    'Learner', 'MonitoringSettings', 'OnlineMonitor', 'SearchOutcome', 'bracket_search',
    'profile_search', 'window_sweep', 'LEARNERS', 'LearningSettings', 'expand_accelerations',
    'trial_count_estimate', 'STAGES', 'Channel', 'ChannelFunctions', 'ChannelResult',
    'LearnedFunctions', 'LearningError', 'LearningProgress', 'PulseSetting', 'Trial',
    'TrialResult', 'channel_key', 'default_channels', 'parse_channel_key',
]
