"""Machine files (--machine-file) and the fit command: round trip, refusals, the outputs."""
import json
import os

from cnc_friction.cli.main import main
from cnc_friction.core import machine_file, params
from cnc_friction.core.runner import MachineConfig
from cnc_friction.core.trace import write_trace
from cnc_friction.experiments import fit
import pytest

CHANGES = {'plant.x.friction.coulomb_N': 25.0, 'plant.x.friction.static_N': 33.0,
           'plant.x.backlash_m': 2e-6, 'controller.x.position.p': 50.0}


def test_machine_file_round_trip(tmp_path):
    config = params.replace(MachineConfig(), CHANGES)
    path = machine_file.write(str(tmp_path / 'm.yaml'), config, MachineConfig(), ['a note'])
    assert machine_file.read_updates(path, MachineConfig()) == CHANGES
    assert machine_file.load(path, MachineConfig()) == config
    assert open(path).read().startswith(machine_file.HEADER)


@pytest.mark.parametrize('text,key,why', [
    ('plant.x.friction.colomb_N: 3\n', 'plant.x.friction.colomb_N', 'unknown parameter'),
    ('plant.x.backlash_m: 0.5\n', 'plant.x.backlash_m', 'above the maximum'),
    ('plant.x.table_mass_kg: -1\n', 'plant.x.table_mass_kg', 'below the minimum'),
    ('plant.x.table_mass_kg: heavy\n', 'plant.x.table_mass_kg', 'expected a number'),
])
def test_machine_file_refuses_unknown_and_out_of_range(tmp_path, text, key, why):
    path = str(tmp_path / 'bad.yaml')
    open(path, 'w').write('plant.x.friction.coulomb_N: 20\n' + text)
    with pytest.raises(machine_file.MachineFileError) as info:
        machine_file.load(path, MachineConfig())
    assert path in str(info.value) and repr(key) in str(info.value) and why in str(info.value)


def test_machine_file_that_is_not_a_mapping(tmp_path):
    path = str(tmp_path / 'list.yaml')
    open(path, 'w').write('- 1\n- 2\n')
    with pytest.raises(machine_file.MachineFileError, match='expected a mapping'):
        machine_file.load(path, MachineConfig())


def test_commands_take_the_machine_file_and_refuse_a_bad_one(tmp_path, capsys):
    good = machine_file.write(str(tmp_path / 'm.yaml'), params.replace(MachineConfig(), CHANGES),
                              MachineConfig())
    run = ['run', 'circle', '--radius-mm', '5', '--json', '--embedded']
    assert main(run + ['--machine-file', good]) == 0
    by_file = json.loads(capsys.readouterr().out)
    sets = sum((['--set', f'{k}={v}'] for k, v in CHANGES.items()), [])
    assert main(run + sets) == 0
    by_set = json.loads(capsys.readouterr().out)
    assert by_file['indicators'] == by_set['indicators']
    bad = str(tmp_path / 'bad.yaml')
    open(bad, 'w').write('plant.x.friction.coulomb_N: -3\n')
    out = str(tmp_path / 'cal')
    for argv in (run + ['--machine-file', bad],
                 ['calibrate', '--quick', '--out', out, '--machine-file', bad],
                 ['trace', str(tmp_path / 't.csv'), '--machine-file', bad]):
        assert main(argv) == 2
        assert 'coulomb_N' in capsys.readouterr().err
    assert not os.path.exists(out) and not os.path.exists(str(tmp_path / 't.csv'))


def test_node_scripts_translate_the_machine_file_to_node_parameters(tmp_path):
    from cnc_friction.nodes import machine_file_overrides
    from cnc_friction.nodes.launch.bring_up import machine_config_overrides
    from cnc_friction.nodes.slave_controller import SlaveController
    from cnc_friction.nodes.worktable_plant import WorktablePlant

    config = params.replace(MachineConfig(), CHANGES)
    path = machine_file.write(str(tmp_path / 'm.yaml'), config, MachineConfig())
    expected = machine_config_overrides(config)
    argv = ['worktable_plant', '--machine-file', path, '--ros-args', '-r', '__ns:=/a']
    args, overrides = machine_file_overrides(WorktablePlant, argv)
    assert args == ['worktable_plant', '--ros-args', '-r', '__ns:=/a']
    assert {p.name: p.value for p in overrides} == expected['worktable_plant']
    _, overrides = machine_file_overrides(SlaveController, argv)
    assert {p.name: p.value for p in overrides} == expected['slave_controller']
    assert machine_file_overrides(WorktablePlant, ['worktable_plant']) == (
        ['worktable_plant'], None)


# ------------------------------------------------------------------------ the fit command

@pytest.fixture(scope='module')
def traces(tmp_path_factory):
    """Return two short traces of a changed machine: one to fit, one held out."""
    d = tmp_path_factory.mktemp('traces')
    true = params.replace(MachineConfig(), CHANGES)
    a = write_trace(str(d / 'a.csv'), fit.emulator_trace(
        true, fit.trace_program((1000.0, 3000.0), 2e-3, 1, dwell_s=0.05)))
    b = write_trace(str(d / 'b.csv'), fit.emulator_trace(
        true, fit.trace_program((1500.0,), 2e-3, 1, dwell_s=0.05)))
    return a, b


def test_fit_command_writes_machine_file_report_and_json(tmp_path, capsys, traces):
    out = str(tmp_path / 'fit')
    base = ['--set', 'controller.x.position.p=50']   # the controller that recorded them
    assert main(['fit', *traces, '--out', out, '--json', '--quiet', '--max-iterations', '2',
                 '--processes', '1'] + base) == 0
    result = json.loads(capsys.readouterr().out)
    assert result['schema'] == 'cnc_friction.fit/1' and result['axis'] == 'x'
    assert [t['file'] for t in result['traces']] == [traces[0]]
    assert result['held_out']['file'] == traces[1]
    for key in ('machine_file', 'json', 'report', 'figure'):
        assert os.path.getsize(result['outputs'][key]) > 0
    fitted = machine_file.load(result['outputs']['machine_file'], MachineConfig())
    assert fitted.controller.x.position.p == 50.0   # the base machine carried over
    names = {r['name'] for r in result['parameters']}
    assert 'plant.x.friction.coulomb_N' in names and 'plant.x.friction.static_N' in names
    assert fitted.plant.x.friction.coulomb_N == pytest.approx(25.0, rel=0.05)
    report = open(result['outputs']['report']).read()
    assert 'held out' in report and 'IDIM-LS' in report


def test_fit_command_refuses_a_bad_trace_and_writes_nothing(tmp_path, capsys, traces):
    bad = str(tmp_path / 'bad.csv')
    lines = open(traces[0]).read().splitlines()
    lines[0] = lines[0].replace('force_N', 'force')
    open(bad, 'w').write('\n'.join(lines) + '\n')
    out = str(tmp_path / 'fit')
    assert main(['fit', traces[0], bad, '--out', out, '--quiet']) == 2
    err = capsys.readouterr().err
    assert 'nothing written' in err and bad in err and 'row 1' in err and 'column force' in err
    assert not os.path.exists(out)


def test_up_gives_the_graph_the_machine_file_as_node_parameters(tmp_path):
    import argparse

    from cnc_friction.cli.graph_link import machine_file_parameters
    from cnc_friction.nodes.launch.bring_up import machine_config_overrides

    config = params.replace(MachineConfig(), CHANGES)
    path = machine_file.write(str(tmp_path / 'm.yaml'), config, MachineConfig())
    got = machine_file_parameters(argparse.Namespace(machine_file=path))
    assert got == machine_config_overrides(config)
    assert got['worktable_plant']['x.backlash_m'] == 2e-6
    assert machine_file_parameters(argparse.Namespace(machine_file=None)) is None


def test_learn_sets_the_machine_file_on_the_running_graph_without_the_nominal_model(tmp_path):
    from cnc_friction.cli.learn_cmd import _set_machine
    from cnc_friction.nodes.launch.bring_up import machine_config_overrides

    class Client:   # records what learn would send
        def __init__(self):
            self.sent = {}

        def set_parameters(self, node, values):
            self.sent[node] = dict(values)

    config = params.replace(MachineConfig(), CHANGES)
    path = machine_file.write(str(tmp_path / 'm.yaml'), config, MachineConfig())
    client = Client()
    _set_machine(client, path)
    expected = machine_config_overrides(config)
    assert client.sent['worktable_plant'] == expected['worktable_plant']
    assert client.sent['slave_controller'] == {
        k: v for k, v in expected['slave_controller'].items() if not k.startswith('nominal.')}
    assert 'gains.x.position.p' in client.sent['slave_controller']
