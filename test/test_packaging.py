"""
Packaging checks: one version everywhere, a valid package.xml, and the colcon build.

The colcon build that a full-ROS user runs (`colcon build`, then
`ros2 run cnc_friction <exe>`) installs what `ros2 run` and ament_index look for.
"""
import configparser
import importlib.metadata
import os
from pathlib import Path
import shutil
import stat
import subprocess
import sys
import sysconfig
import xml.etree.ElementTree as ET

import cnc_friction
import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'cnc_friction'
EXECUTABLES = ('worktable_plant', 'slave_controller', 'learning_supervisor',
               'performance_monitor', 'cnc-friction')
EXEC_DEPENDS = ('rclpy', 'std_msgs', 'sensor_msgs', 'trajectory_msgs', 'diagnostic_msgs',
                'std_srvs', 'rcl_interfaces', 'rosgraph_msgs', 'python3-numpy',
                'python3-scipy', 'python3-matplotlib', 'python3-rosbags')
# Only the tests read YAML (config/*.yaml).
TEST_DEPENDS = ('python3-pytest', 'python3-hypothesis', 'python3-yaml')
# Whatever a build run in the repo could leave behind; none of it may appear.
BUILD_LEFTOVERS = ('build', 'install', 'log')
COLCON_TIMEOUT_S = 120


def package_xml():
    return ET.parse(REPO / 'package.xml').getroot()


def setup_py_version():
    # Ask setup.py itself, so the test covers how it reads the version, not a copy of it.
    out = subprocess.run([sys.executable, 'setup.py', '--version'], cwd=REPO, check=True,
                         capture_output=True, text=True, timeout=60).stdout
    return out.strip().splitlines()[-1]


def test_versions_agree():
    xml_version = package_xml().findtext('version')
    assert xml_version == cnc_friction.__version__ == setup_py_version()


def test_package_xml_declares_ament_python_and_dependencies():
    root = package_xml()
    assert root.get('format') == '3'
    assert root.findtext('name') == PACKAGE
    assert root.findtext('export/build_type') == 'ament_python'
    assert root.findtext('license') == 'Apache-2.0'
    assert root.findtext('maintainer') == 'cnc_friction developers'
    exec_depends = {e.text for e in root.findall('exec_depend')}
    assert set(EXEC_DEPENDS) <= exec_depends, set(EXEC_DEPENDS) - exec_depends
    assert set(TEST_DEPENDS) <= {e.text for e in root.findall('test_depend')}
    assert 'python3-yaml' not in exec_depends


def test_package_xml_is_valid_for_ros_tools():
    # catkin_pkg is the parser colcon-ros, rosdep and bloom use; validate() applies REP 149.
    catkin_pkg_package = pytest.importorskip('catkin_pkg.package')
    parsed = catkin_pkg_package.parse_package(str(REPO / 'package.xml'))
    parsed.validate()
    assert parsed.get_build_type() == 'ament_python'


def test_setup_cfg_puts_executables_where_ros2_run_looks():
    cfg = configparser.ConfigParser()
    cfg.read(REPO / 'setup.cfg')
    assert cfg['develop']['script_dir'] == '$base/lib/' + PACKAGE
    assert cfg['install']['install_scripts'] == '$base/lib/' + PACKAGE


def test_editable_install_puts_console_scripts_in_venv_bin():
    # Guards the `--use-pep517` choice in scripts/setup: the legacy `setup.py develop`
    # path would honour [develop] script_dir and hide .venv/bin/cnc-friction.
    try:
        importlib.metadata.distribution(PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        pytest.skip('cnc_friction is not installed in this interpreter (run scripts/setup)')
    if sys.prefix == sys.base_prefix:
        pytest.skip('not running inside a virtual environment')
    scripts_dir = Path(sysconfig.get_path('scripts'))
    for exe in EXECUTABLES:
        assert (scripts_dir / exe).is_file(), f'{exe} missing from {scripts_dir}'


def colcon_command():
    # Prefer the colcon installed next to this interpreter (the .venv), not one on PATH.
    candidate = Path(sys.executable).with_name('colcon')
    if candidate.is_file():
        return [str(candidate)]
    try:
        import colcon_core  # noqa: F401
    except ImportError:
        pytest.fail('colcon is not installed in this interpreter; run scripts/setup '
                    '(requirements.txt pins colcon-core, colcon-ros, colcon-python-setup-py)')
    return [sys.executable, '-m', 'colcon']


def colcon_build(source, workdir):
    """Run `colcon build` on `source` with every output directory under `workdir`."""
    env = dict(os.environ)
    # A user's ~/.colcon defaults (e.g. symlink-install) or a sourced workspace must not
    # change what this test builds.
    env['COLCON_HOME'] = str(workdir / 'colcon_home')
    for name in ('COLCON_DEFAULTS_FILE', 'COLCON_LOG_PATH', 'COLCON_EXTENSION_BLOCKLIST'):
        env.pop(name, None)
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    cmd = colcon_command() + [
        '--log-base', str(workdir / 'log'),
        'build',
        '--base-paths', str(source),
        '--build-base', str(workdir / 'build'),
        '--install-base', str(workdir / 'install'),
        '--event-handlers', 'console_direct+',
    ]
    result = subprocess.run(cmd, cwd=workdir, env=env, capture_output=True, text=True,
                            timeout=COLCON_TIMEOUT_S)
    assert result.returncode == 0, (
        f'colcon build failed ({result.returncode}):\n{result.stdout[-6000:]}\n'
        f'{result.stderr[-6000:]}')
    # Isolated install (colcon's default): <install>/<pkg>/...
    prefix = workdir / 'install' / PACKAGE
    assert prefix.is_dir(), f'no {prefix}; colcon output:\n{result.stdout[-3000:]}'
    return prefix


@pytest.fixture(scope='module')
def repo_build(tmp_path_factory):
    workdir = tmp_path_factory.mktemp('colcon')
    before = {name: (REPO / name).exists() for name in BUILD_LEFTOVERS}
    prefix = colcon_build(REPO, workdir)
    return prefix, before


def test_colcon_build_installs_executables_for_ros2_run(repo_build):
    prefix, _ = repo_build
    lib = prefix / 'lib' / PACKAGE
    for exe in EXECUTABLES:
        path = lib / exe
        assert path.is_file(), f'{path} missing'
        assert path.stat().st_mode & stat.S_IXUSR, f'{path} is not executable'


def test_colcon_build_installs_ament_index_marker_and_package_xml(repo_build):
    prefix, _ = repo_build
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    installed_xml = prefix / 'share' / PACKAGE / 'package.xml'
    assert installed_xml.read_bytes() == (REPO / 'package.xml').read_bytes()
    for yaml_file in sorted((REPO / 'config').glob('*.yaml')):
        assert (prefix / 'share' / PACKAGE / 'config' / yaml_file.name).is_file()


def test_colcon_build_installs_an_importable_package(repo_build):
    prefix, _ = repo_build
    # Found by globbing: Debian's Python names the directory dist-packages or adds local/.
    sites = [p.parent for p in prefix.glob('**/*-packages/' + PACKAGE)]
    assert len(sites) == 1, sites
    site = sites[0]
    # PYTHONPATH comes before the venv's editable path, so this imports the installed copy.
    env = dict(os.environ, PYTHONPATH=str(site))
    out = subprocess.run([sys.executable, '-c',
                          'import cnc_friction; print(cnc_friction.__file__)'],
                         cwd=prefix, env=env, check=True, capture_output=True, text=True,
                         timeout=60).stdout.strip()
    assert Path(out).is_relative_to(prefix), out
    dists = [d for d in importlib.metadata.distributions(path=[str(site)])
             if d.metadata['Name'].replace('-', '_') == PACKAGE]
    assert len(dists) == 1
    scripts = {ep.name for ep in dists[0].entry_points if ep.group == 'console_scripts'}
    assert scripts == set(EXECUTABLES)


def test_colcon_build_leaves_the_source_tree_clean(repo_build):
    _, before = repo_build
    for name, existed in before.items():
        if not existed:
            assert not (REPO / name).exists(), f'colcon left {name}/ in the repository'


TOP_LEVEL_SKIP = {'.venv', '.git', 'out', '.pytest_cache', '.hypothesis', *BUILD_LEFTOVERS}


def ignore_untracked(directory, names):
    skip = {n for n in names if n == '__pycache__' or n.endswith('.egg-info')}
    if Path(directory) == REPO:
        skip |= TOP_LEVEL_SKIP & set(names)
    return skip


def test_config_yaml_glob_is_installed(tmp_path):
    # config/ may still be empty in the repo, so build a copy with one probe file in it.
    source = tmp_path / 'src' / PACKAGE
    shutil.copytree(REPO, source, ignore=ignore_untracked)
    (source / 'config').mkdir(exist_ok=True)
    (source / 'config' / 'zz_packaging_probe.yaml').write_text('probe: {}\n')
    prefix = colcon_build(source, tmp_path)
    assert (prefix / 'share' / PACKAGE / 'config' / 'zz_packaging_probe.yaml').is_file()
