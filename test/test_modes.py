"""
The table of compensation modes (core/modes.py): its invariants and its refusals.

The predicates are checked against the tuples the modules kept before the table owned the
modes, written out here as they were.
"""
from cnc_friction.core import modes
from cnc_friction.core import params
from cnc_friction.core.compensation import AxisCompensator, CompensationParams, PulseFunctions
from cnc_friction.core.controller import ControllerParams
from cnc_friction.core.learning.trials import trial_functions
from cnc_friction.core.learning.types import PulseSetting, Trial
from cnc_friction.core.servo import observer_bandwidths_rad_s, ServoController
import pytest

# The tuples of core/compensation.py, experiments/paper.py, figures.py and demo.py before.
OLD_MODES = ('none', 'dob', 'dob_paper', 'pulse', 'shaped_pulse', 'decaying_pulse',
             'position_pulse', 'feedforward', 'feedforward_dob')
OLD_LEARNED = ('pulse', 'shaped_pulse', 'decaying_pulse', 'position_pulse', 'feedforward',
               'feedforward_dob')
OLD_VELOCITY_PULSE = ('pulse', 'shaped_pulse', 'decaying_pulse')
OLD_FEEDFORWARD = ('feedforward', 'feedforward_dob')
OLD_DOB = ('dob', 'feedforward_dob')   # the design rule's observer
OLD_REPORT_ORDER = ('none', 'dob_paper', 'dob', 'pulse', 'shaped_pulse', 'decaying_pulse',
                    'position_pulse', 'feedforward', 'feedforward_dob', 'friction_free')
OLD_SUMMARY = {'none': 'none', 'dob_paper': 'DOB paper', 'dob': 'DOB', 'pulse': 'pulse',
               'shaped_pulse': 'slow fall', 'decaying_pulse': 'decaying',
               'position_pulse': 'pos. pulse', 'feedforward': 'feed-fwd',
               'friction_free': 'friction-free'}
# The controls' laws (issue 20), rows after the old modes.
CONTROLS = ('sinumerik', 'heidenhain', 'fagor', 'isg')
# Units a parameter or function name may end in (the project's rule: units in every name);
# the controls' parameters in the controls' own units, or a switch.
UNITS = ('_s', '_m', '_m_s', '_A', '_rad_s', '_periods', '_constants', '_mm_min', '_m_s2',
         '_mm', '_ms', '_0_1um', '_cycles', '_ENABLE', '_exponential')


def test_the_predicates_agree_with_the_old_tuples():
    assert set(modes.names()) == set(OLD_MODES + CONTROLS)
    assert len(modes.names()) == len(OLD_MODES + CONTROLS)
    assert modes.modes_of_kind(modes.CONTROL_LAW) == CONTROLS
    assert modes.learned_modes() == OLD_LEARNED
    assert modes.modes_of_kind(modes.VELOCITY_PULSE) == OLD_VELOCITY_PULSE
    assert modes.modes_of_kind(modes.CURRENT_FEEDFORWARD) == OLD_FEEDFORWARD
    assert modes.modes_of_kind(modes.POSITION_PULSE) == ('position_pulse',)
    assert modes.modes_of_kind(modes.OBSERVER) == ('dob_paper', 'dob')
    assert tuple(m.name for m in modes.MODES
                 if m.observer == modes.OBSERVER_DESIGNED) == OLD_DOB
    assert modes.observer_modes() == ('dob_paper', 'dob', 'feedforward_dob')
    assert [m.name for m in modes.MODES if m.combination] == ['feedforward_dob']
    order = OLD_REPORT_ORDER[:-1] + CONTROLS + OLD_REPORT_ORDER[-1:]
    assert tuple(m.name for m in modes.REPORT_ROWS) == order
    assert modes.names() == order[:-1]
    assert {m.name: m.summary_label for m in modes.REPORT_ROWS
            if m.summary_label is not None and not m.control_law} == OLD_SUMMARY


def test_every_mode_has_a_kind_labels_a_style_and_units_in_its_names():
    slave = set(params.flatten(ControllerParams())) | set(
        params.flatten(CompensationParams(), 'compensation.'))
    for m in modes.REPORT_ROWS:
        assert m.kind in modes.KINDS + (modes.REFERENCE,), m.name
        assert m.label and m.colour.startswith('#') and m.linestyle in ('-', '--', '-.', ':')
        assert m.observer in (modes.OBSERVER_OFF, modes.OBSERVER_DESIGNED, modes.OBSERVER_PAPER)
        # Compensation is on in the ISO 230-4 report exactly where something compensates.
        assert (m.circular_label is not None) == m.compensates, m.name
        for name in m.parameters:
            assert name in slave, (m.name, name)   # a slave parameter, as the slave names it
            assert name.endswith(UNITS), (m.name, name)
        for f in m.functions:
            assert f.name.endswith(UNITS) and f.unit and f.meaning, (m.name, f)
        # A learned mode takes an amplitude and a duration; the others take nothing.
        assert len(m.functions) == (2 if m.learned else 0)
        assert m.learned == (m.kind in (modes.VELOCITY_PULSE, modes.POSITION_PULSE,
                                        modes.CURRENT_FEEDFORWARD))
        assert m.observer_on == (m.observer != modes.OBSERVER_OFF)
    assert len({m.colour for m in modes.REPORT_ROWS}) == len(modes.REPORT_ROWS)
    assert len({m.label for m in modes.REPORT_ROWS}) == len(modes.REPORT_ROWS)
    pulse = {p.name: p.default for p in modes.parameter_specs('decaying_pulse')}
    assert pulse == {'compensation.rise_time_s': 0.002, 'compensation.max_amplitude_m_s': 0.05,
                     'compensation.decay_time_constants': 1.0}
    assert [p.default for p in modes.parameter_specs('dob_paper')] == [14.0]
    # The CompensationParams choices are the table's names.
    spec = next(s for s in params.specs(CompensationParams) if s.name == 'mode')
    assert spec.choices == modes.names()


def test_hand_set_values_and_learner_scales():
    assert modes.mode('pulse').hand_set == (1.0e-3, 0.040)
    assert modes.mode('position_pulse').hand_set == (None, 0.040)   # the amplitude: given
    assert modes.mode('feedforward').hand_set == (0.17, 2.0e-6)
    assert modes.mode('none').hand_set == (None, None)
    assert modes.mode('pulse').learner_scales == (1.0, 1.0)
    assert modes.mode('position_pulse').learner_scales == (0.02, 1.0)
    assert modes.mode('feedforward_dob').learner_scales == (100.0, 1.0e-4)
    assert modes.mode('dob').learner_scales == (1.0, 1.0)
    assert modes.function('swing_A').hand_set == 0.17
    assert modes.taking('duration_s') == ('pulse', 'shaped_pulse', 'decaying_pulse',
                                          'position_pulse')
    # The trial's pulse in the learner's units, as the position pulse takes it: times 20 ms.
    trial = Trial(reverse_acceleration_m_s2=0.01, pulses={'x': PulseSetting(0.002, 0.03, 0.002)},
                  monitoring_time_s=0.2, stage='coarse_learning_stage')
    f = trial_functions(trial, 'position_pulse')
    amplitude, duration = f.lookup('x', 1)
    assert amplitude(0.01) == pytest.approx(0.002 * 0.02, rel=1e-12)
    assert duration(0.01) == pytest.approx(0.03, rel=1e-12)


def test_the_servo_runs_what_the_table_says():
    controller = ControllerParams()
    designed = (123.0, 456.0)
    paper = (controller.observer.paper_bandwidth_rad_s,) * 2
    for m in modes.MODES:
        g = observer_bandwidths_rad_s(m.name, controller, designed)
        assert g == {modes.OBSERVER_OFF: (0.0, 0.0), modes.OBSERVER_DESIGNED: designed,
                     modes.OBSERVER_PAPER: paper}[m.observer], m.name
        servo = ServoController(controller, CompensationParams(mode=m.name), None, designed)
        assert [ax.dob is not None for ax in servo.axes] == [m.observer_on] * 2
        c = AxisCompensator('x', CompensationParams(mode=m.name), 0.001, PulseFunctions())
        assert (c.velocity, c.position, c.feedforward) == (
            m.velocity_pulse, m.position_pulse, m.feedforward), m.name
        assert c.decaying == (m.name == 'decaying_pulse')
        assert (c.fall_time_s is not None) == (m.name == 'shaped_pulse')
        assert c.law == (m.name if m.name in CONTROLS else None)


def test_an_unknown_name_is_refused_with_the_known_ones():
    for bad in ('magic', '', 'Pulse', 'friction_free', None, 3):
        assert not modes.is_valid(bad)
        with pytest.raises(modes.UnknownMode) as e:
            modes.mode(bad)
        assert 'none, dob_paper, dob, pulse' in str(e.value) and 'feedforward_dob' in str(e.value)
        assert isinstance(e.value, ValueError)
    with pytest.raises(ValueError, match='the kinds are none, observer'):
        modes.modes_of_kind('spring')
    with pytest.raises(ValueError, match='the functions are'):
        modes.function('stiffness_N_m')
    with pytest.raises(modes.UnknownMode, match='the rows are'):
        modes.report_row('friction_model_bound')
    # The reports' references are rows but no modes; in the reports' order, others last.
    assert modes.report_row('friction_free').kind == modes.REFERENCE
    assert modes.in_report_order(['zz', 'friction_free', 'pulse', 'none', 'aa']) == [
        'none', 'pulse', 'friction_free', 'aa', 'zz']
    # The servo refuses an unknown mode with the same reason, before anything is built.
    with pytest.raises(modes.UnknownMode, match='unknown compensation mode'):
        AxisCompensator('x', CompensationParams(mode='magic'), 0.001)
