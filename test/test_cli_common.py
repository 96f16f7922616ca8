"""The subcommands' shared NAME=VALUE parsing (cli/common.py): one rule, --set and --learning."""
from cnc_friction.cli.common import assignments, CliError, learning_settings
from cnc_friction.core.learning import LearningSettings
import pytest


def test_assignments_read_values_and_refuse_what_is_no_assignment():
    assert assignments(['a.b=1', ' c = 2.5', 'd=true', 'e=text '], '--set') == {
        'a.b': 1, 'c': 2.5, 'd': True, 'e': 'text'}
    assert assignments(None, '--set') == {}
    for bad in ('no_equals', '=1'):
        with pytest.raises(CliError) as err:
            assignments([bad], '--learning')
        assert err.value.code == 2
        assert str(err.value) == f'--learning expects NAME=VALUE, got {bad!r}'


def test_learning_settings_on_the_defaults_checked_with_the_options_name():
    s = learning_settings(['coarse_iterations=8'], learner='paper')
    assert s.coarse_iterations == 8 and s.learner == 'paper'
    assert learning_settings([]) == LearningSettings()
    with pytest.raises(CliError, match=r'^--set: .*n1'):
        learning_settings(['n1=0'], '--set')          # a value out of its range
    with pytest.raises(CliError, match=r'^--learning: .*unknown'):
        learning_settings(['no_such_setting=1'])
