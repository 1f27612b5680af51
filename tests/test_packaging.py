"""Checks of the ament_python layout of the colcon workspace after a build.

They read the source packages under src/ and the install space that
`make setup` (colcon build in ros2_ws/) produces.
"""
import ast
import configparser
import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

PACKAGES = ['maglev_core', 'maglev_interfaces', 'maglev_log', 'maglev_sim', 'maglev_controller',
            'maglev_monitor', 'maglev_bringup']
#: the packages that start ROS nodes (the others are libraries; maglev_log is the log format, a
#: library without rclpy, with its recorder and replay nodes beside it in maglev_log.nodes)
NODE_PACKAGES = ['maglev_sim', 'maglev_controller', 'maglev_monitor', 'maglev_log']
PY_DIR = f'python{sys.version_info.major}.{sys.version_info.minor}'


def _setup_py_console_scripts(setup_py: Path) -> list[str]:
    """Names of the console_scripts declared in a setup.py (parsed, not run)."""
    tree = ast.parse(setup_py.read_text(), filename=str(setup_py))
    names = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup'):
            continue
        for kw in node.keywords:
            if kw.arg != 'entry_points':
                continue
            entry_points = ast.literal_eval(kw.value)
            for spec in entry_points.get('console_scripts', []):
                names.append(spec.split('=', 1)[0].strip())
    return names


def _installed_console_scripts(install_dir: Path, pkg: str) -> list[str]:
    """Names from the installed egg-info's entry_points.txt, [console_scripts]."""
    site = install_dir / pkg / 'lib' / PY_DIR / 'site-packages'
    egg_infos = sorted(site.glob(f'{pkg}-*.egg-info'))
    assert egg_infos, f'no {pkg}-*.egg-info in {site}'
    ep = egg_infos[0] / 'entry_points.txt'
    if not ep.exists():   # setuptools writes none when there are no entry points
        return []
    parser = configparser.ConfigParser(delimiters=('=',))
    parser.optionxform = str
    parser.read(ep)
    if not parser.has_section('console_scripts'):
        return []
    return list(parser['console_scripts'])


def _executable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.X_OK)


@pytest.fixture(scope='module', autouse=True)
def _built(install_dir: Path):
    assert (install_dir / 'setup.bash').is_file(), (
        f'{install_dir} is not a colcon install space: run `make setup` first')


@pytest.mark.parametrize('pkg', PACKAGES)
def test_package_xml_format3_ament_python(repo_root: Path, pkg: str):
    root = ET.parse(repo_root / 'src' / pkg / 'package.xml').getroot()
    assert root.tag == 'package'
    assert root.get('format') == '3'
    assert root.findtext('name') == pkg
    assert root.findtext('export/build_type') == 'ament_python'
    assert root.findtext('license') == 'Apache-2.0'
    assert 'python3-pytest' in [e.text for e in root.findall('test_depend')]
    exec_deps = {e.text for e in root.findall('exec_depend')}
    if pkg in NODE_PACKAGES:
        assert 'rclpy' in exec_deps and 'maglev_interfaces' in exec_deps
    if pkg == 'maglev_core':
        assert 'rclpy' not in exec_deps


@pytest.mark.parametrize('pkg', PACKAGES)
def test_setup_cfg_script_dirs(repo_root: Path, pkg: str):
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(repo_root / 'src' / pkg / 'setup.cfg')
    assert cfg.get('install', 'install_scripts') == f'$base/lib/{pkg}'
    assert cfg.get('develop', 'script_dir') == f'$base/lib/{pkg}'


@pytest.mark.parametrize('pkg', PACKAGES)
def test_resource_marker(repo_root: Path, install_dir: Path, pkg: str):
    assert (repo_root / 'src' / pkg / 'resource' / pkg).is_file()
    marker = install_dir / pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg
    assert marker.is_file(), f'{marker} missing: ament index cannot find {pkg}'


@pytest.mark.parametrize('pkg', PACKAGES)
def test_installed_package_xml(install_dir: Path, pkg: str):
    installed = install_dir / pkg / 'share' / pkg / 'package.xml'
    assert installed.is_file()
    assert ET.parse(installed).getroot().findtext('name') == pkg


@pytest.mark.parametrize('pkg', PACKAGES)
def test_python_package_installed(install_dir: Path, pkg: str):  # noqa: D103
    site = install_dir / pkg / 'lib' / PY_DIR / 'site-packages'
    assert (site / pkg / '__init__.py').is_file()


@pytest.mark.parametrize('pkg', PACKAGES)
def test_console_scripts_installed(repo_root: Path, install_dir: Path, pkg: str):
    declared = _setup_py_console_scripts(repo_root / 'src' / pkg / 'setup.py')
    installed_meta = _installed_console_scripts(install_dir, pkg)
    # A setup.py change that has not been rebuilt shows up here.
    assert sorted(declared) == sorted(installed_meta)
    lib = install_dir / pkg / 'lib' / pkg
    for name in declared:
        assert _executable(lib / name), f'{lib / name} missing or not executable'


def test_ros2_run_maglev_executable(install_dir: Path):
    # `ros2 run maglev_bringup maglev` looks for an executable in lib/maglev_bringup.
    exe = install_dir / 'maglev_bringup' / 'lib' / 'maglev_bringup' / 'maglev'
    assert _executable(exe), f'{exe} missing or not executable'
    first_line = exe.read_text().splitlines()[0]
    assert first_line.startswith('#!')
    interpreter = Path(first_line[2:].split()[0])
    assert _executable(interpreter), f'shebang interpreter {interpreter} not executable'


def test_config_installed(repo_root: Path, install_dir: Path):
    share = install_dir / 'maglev_bringup' / 'share' / 'maglev_bringup'
    assert (share / 'config' / 'vehicle_tr08.yaml').is_file()
    assert (share / 'launch' / 'maglev.launch.py').is_file()
    # the alias `ros2 launch maglev_sim maglev.launch.py` is installed too
    assert (install_dir / 'maglev_sim' / 'share' / 'maglev_sim' / 'launch' / 'maglev.launch.py').is_file()
    # the core ships the vehicle file itself (a pip install without the repo or ROS)
    site = install_dir / 'maglev_core' / 'lib' / PY_DIR / 'site-packages'
    assert (site / 'maglev_core' / 'data' / 'vehicle_tr08.yaml').is_file()
    # Every file under config/ (with its subfolders) is installed.
    src_cfg = repo_root / 'config'
    for f in src_cfg.rglob('*'):
        rel = f.relative_to(src_cfg)
        if f.is_file() and not any(part.startswith('.') for part in rel.parts):
            assert (share / 'config' / rel).is_file(), f'config/{rel} not installed'


def test_config_symlink(repo_root: Path):
    link = repo_root / 'src' / 'maglev_bringup' / 'config'
    assert link.is_symlink()
    assert os.readlink(link) == '../../config'
    assert link.resolve() == (repo_root / 'config').resolve()


def test_workspace_src_symlink(repo_root: Path):
    link = repo_root / 'ros2_ws' / 'src'
    assert link.is_symlink()
    assert os.readlink(link) == '../src'
