"""Static checks of the container files in docker/ (no container engine, no ROS node).

What is checked here: the Dockerfile's COPY sources exist in the build context (the
repository root) and pass docker/Dockerfile.dockerignore; the order of the build steps
(manifests before rosdep, sources before colcon); the entrypoint (run with stand-in setup
scripts); every package.xml dependency and every Python import of the package sources has a
source in the image (rosdep key, the base image, or docker/requirements-pip.txt, pinned like
requirements.txt); and docker/compose.yaml: services, executables, params files and node
names, one ROS_DOMAIN_ID, the DDS network setup, stop signals and the recorder's volume.

What needs a container engine (not done here): that the image builds, rosdep resolves the keys
on noble, the nodes run with Ubuntu's numpy/scipy, and Fast DDS discovery and shared memory
work across the containers.
"""
from __future__ import annotations

import ast
import json
import os
import re
import shlex
import subprocess
import sys
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path, PurePosixPath

import pytest
import yaml

REPO = Path(__file__).resolve().parent.parent
DOCKER = REPO / 'docker'
DOCKERFILE = DOCKER / 'Dockerfile'
DOCKERIGNORE = DOCKER / 'Dockerfile.dockerignore'   # BuildKit: <Dockerfile>.dockerignore
COMPOSE = DOCKER / 'compose.yaml'
ENTRYPOINT = DOCKER / 'entrypoint.sh'
PIP_FILE = DOCKER / 'requirements-pip.txt'
SRC = REPO / 'src'     # ros2_ws/src is a symlink to it
PACKAGES = ('maglev_core', 'maglev_interfaces', 'maglev_log', 'maglev_sim', 'maglev_controller',
            'maglev_monitor', 'maglev_bringup')

# rosdep keys the package.xml files may use. A new dependency must be added here, after
# checking that rosdep resolves it for Jazzy on Ubuntu 24.04 noble.
#: ROS 2 Jazzy packages (rosdistro jazzy/distribution.yaml; apt ros-jazzy-<name>); their Python
#: import name is the package name.
ROS_PACKAGE_KEYS = {
    'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'sensor_msgs', 'geometry_msgs',
    'diagnostic_msgs', 'rosgraph_msgs', 'launch', 'launch_ros', 'ament_index_python', 'lifecycle_msgs',
}
#: system keys of rosdistro's rosdep/python.yaml (Ubuntu noble apt packages) -> import name
SYSTEM_KEY_IMPORTS = {
    'python3-numpy': 'numpy',
    'python3-scipy': 'scipy',
    'python3-yaml': 'yaml',
    'python3-matplotlib': 'matplotlib',
    'python3-pytest': 'pytest',
    'python3-setuptools': 'setuptools',
}
KNOWN_ROSDEP_KEYS = ROS_PACKAGE_KEYS | set(SYSTEM_KEY_IMPORTS)
#: keys the ros:jazzy image (ros-base) installs whether a package.xml declares them or not:
#: rclpy and its interfaces, the launch system (ros_core), setuptools (colcon needs it).
IN_BASE_IMAGE = {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'launch', 'launch_ros',
                 'ament_index_python', 'python3-setuptools'}
#: PyPI distributions that apt provides through the keys above: pip must not replace them
#: (a pip numpy under Ubuntu's scipy breaks scipy).
APT_PYTHON_DISTS = {'numpy', 'scipy', 'pyyaml', 'matplotlib', 'pytest', 'setuptools'}
#: import name -> PyPI distribution, where they differ
IMPORT_TO_DIST = {'yaml': 'pyyaml', 'distributed': 'dask',   # dask[distributed] provides it
                  'foxglove': 'foxglove-sdk'}
#: gone from Python 3.12 (noble's python3) though present in the venv's 3.11
REMOVED_IN_PY312 = {'distutils', 'imp', 'asynchat', 'asyncore', 'smtpd'}

SERVICES = ('plant', 'aero', 'controller1', 'controller2', 'controller3', 'controller4',
            'monitor', 'recorder')


# --------------------------------------------------------------------------- helpers
def _norm(dist: str) -> str:
    """PEP 503 normalized distribution name."""
    return re.sub(r'[-_.]+', '-', dist).lower()


def _instructions(text: str) -> list[tuple[str, str]]:
    """Dockerfile instructions as (KEYWORD, rest), continuation lines joined, comments dropped."""
    out, buf = [], ''
    for raw in text.splitlines():
        line = raw.strip()
        if line.startswith('#') or (not buf and not line):
            continue
        if line.endswith('\\'):
            buf += line[:-1] + ' '
            continue
        buf += line
        keyword, _, rest = buf.strip().partition(' ')
        out.append((keyword.upper(), rest.strip()))
        buf = ''
    assert not buf, 'Dockerfile ends inside a continuation line'
    return out


def _args(rest: str) -> list[str]:
    rest = rest.strip()
    return json.loads(rest) if rest.startswith('[') else shlex.split(rest)


class Dockerfile:
    """The parts of docker/Dockerfile the tests need, in build order."""

    def __init__(self, path: Path):
        self.instructions = _instructions(path.read_text())
        self.pre_from_args = {}
        self.froms = []
        self.copies = []      # dicts: index, flags, srcs, dest (absolute), dest_is_dir
        self.runs = []        # (index, text, workdir)
        self.entrypoint = None
        workdir, seen_from = '/', False
        for i, (kw, rest) in enumerate(self.instructions):
            if kw == 'ARG' and not seen_from:
                name, _, default = rest.partition('=')
                self.pre_from_args[name.strip()] = default.strip() or None
            elif kw == 'FROM':
                seen_from = True
                self.froms.append(rest)
            elif kw == 'WORKDIR':
                workdir = str(PurePosixPath(workdir) / rest.strip())
            elif kw in ('COPY', 'ADD'):
                toks = _args(rest)
                flags = [t for t in toks if t.startswith('--')]
                paths = [t for t in toks if not t.startswith('--')]
                assert len(paths) >= 2, f'{kw} {rest}: needs a source and a destination'
                *srcs, dest = paths
                dest_is_dir = dest.endswith('/') or len(srcs) > 1
                dest_abs = str(PurePosixPath(workdir) / dest)
                self.copies.append(dict(index=i, kw=kw, flags=flags, srcs=srcs, dest=dest_abs,
                                        dest_is_dir=dest_is_dir))
            elif kw == 'RUN':
                self.runs.append((i, rest, workdir))
            elif kw == 'ENTRYPOINT':
                self.entrypoint = _args(rest)

    def copy_of(self, src: str) -> dict:
        """The COPY whose source is `src` (repo-relative, trailing / ignored)."""
        hits = [c for c in self.copies if src.rstrip('/') in [s.rstrip('/') for s in c['srcs']]]
        assert hits, f'the Dockerfile copies no {src}'
        return hits[-1]

    def container_to_repo(self, container_path: str, before: int | None = None) -> Path | None:
        """The repository file a path of the image comes from (later COPYs win), counting
        only the COPYs before instruction number `before` if given."""
        p = PurePosixPath(container_path)
        copies = [c for c in self.copies if before is None or c['index'] < before]
        for c in reversed(copies):
            for s in c['srcs']:
                src = REPO / s
                if src.is_dir():
                    dest = PurePosixPath(c['dest'])
                    if p == dest or dest in p.parents:
                        return src / p.relative_to(dest)
                else:
                    dest = PurePosixPath(c['dest'])
                    if c['dest_is_dir']:
                        dest = dest / PurePosixPath(s).name
                    if p == dest:
                        return src
        return None

    def run_index(self, needle: str) -> tuple[int, str, str]:
        hits = [r for r in self.runs if needle in r[1]]
        assert hits, f'no RUN instruction with {needle!r}'
        return hits[0]


def _glob_regex(pattern: str) -> re.Pattern:
    """A .dockerignore pattern (Go filepath.Match plus **) as a regex."""
    out, i = '', 0
    while i < len(pattern):
        if pattern.startswith('**/', i):
            out, i = out + '(?:.*/)?', i + 3
        elif pattern.startswith('**', i):
            out, i = out + '.*', i + 2
        elif pattern[i] == '*':
            out, i = out + '[^/]*', i + 1
        elif pattern[i] == '?':
            out, i = out + '[^/]', i + 1
        elif pattern[i] == '[':
            j = pattern.index(']', i)
            out, i = out + pattern[i:j + 1], j + 1
        else:
            out, i = out + re.escape(pattern[i]), i + 1
    return re.compile(out + r'\Z')


def _ignore_rules(path: Path) -> list[tuple[bool, re.Pattern]]:
    rules = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith('#'):
            continue
        negate = line.startswith('!')
        pat = os.path.normpath(line[1:].strip() if negate else line).lstrip('/')
        rules.append((negate, _glob_regex(pat)))
    return rules


def _excluded(rel: str, rules) -> bool:
    """Docker's rule: the last pattern matching the path or one of its parents decides."""
    parts = rel.split('/')
    prefixes = ['/'.join(parts[:k]) for k in range(1, len(parts) + 1)]
    excluded = False
    for negate, rx in rules:
        if any(rx.match(p) for p in prefixes):
            excluded = not negate
    return excluded


def _is_artefact(rel: str) -> bool:
    return bool(re.search(r'(^|/)(__pycache__|[^/]*\.egg-info)(/|$)|\.py[cod]$', rel))


def _interpolate(value, env=None):
    """Compose variable interpolation (${VAR:-default}, ${VAR-default}, ${VAR}, $$)."""
    env = {} if env is None else env
    if isinstance(value, dict):
        return {k: _interpolate(v, env) for k, v in value.items()}
    if isinstance(value, list):
        return [_interpolate(v, env) for v in value]
    if not isinstance(value, str):
        return value

    def sub(m):
        if m.group(0) == '$$':
            return '$'
        name, op, default = m.group(1), m.group(2), m.group(3) or ''
        if op == ':-':
            return env.get(name) or default
        if op == '-':
            return env.get(name, default)
        return env.get(name, '')
    return re.sub(r'\$\$|\$\{([A-Za-z_][A-Za-z0-9_]*)(?:(:-|-)([^}]*))?\}', sub, value)


def _environment(service: dict) -> dict:
    env = service.get('environment') or {}
    if isinstance(env, list):
        env = dict(e.split('=', 1) if '=' in e else (e, None) for e in env)
    return {k: (None if v is None else str(v)) for k, v in env.items()}


def _command(service: dict) -> list[str]:
    cmd = service.get('command')
    assert cmd, 'no command'
    return [str(c) for c in cmd] if isinstance(cmd, list) else shlex.split(cmd)


def _ros_args(cmd: list[str]) -> dict:
    """Node name, params files and -p parameters of a `ros2 run ... --ros-args ...` line."""
    assert '--ros-args' in cmd, f'{cmd}: no --ros-args'
    args = cmd[cmd.index('--ros-args') + 1:]
    out = {'node': None, 'params_files': [], 'params': {}}
    i = 0
    while i < len(args):
        flag = args[i]
        if flag in ('-r', '--remap', '-p', '--param', '--params-file'):
            assert i + 1 < len(args), f'{cmd}: {flag} without a value'
            val = args[i + 1]
            if flag in ('-r', '--remap'):
                lhs, _, rhs = val.partition(':=')
                if lhs == '__node':
                    out['node'] = rhs
            elif flag in ('-p', '--param'):
                name, sep, v = val.partition(':=')
                assert sep and name, f'{cmd}: malformed parameter {val!r}'
                out['params'][name] = yaml.safe_load(v)
            else:
                out['params_files'].append(val)
            i += 2
        elif flag == '--':
            break
        else:
            i += 1
    return out


def _console_scripts(pkg: str) -> set[str]:
    """console_scripts names declared in src/<pkg>/setup.py (parsed, not run)."""
    setup_py = SRC / pkg / 'setup.py'
    names = set()
    for node in ast.walk(ast.parse(setup_py.read_text(), filename=str(setup_py))):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup':
            for kw in node.keywords:
                if kw.arg == 'entry_points':
                    for spec in ast.literal_eval(kw.value).get('console_scripts', []):
                        names.add(spec.split('=', 1)[0].strip())
    return names


def _package_deps(pkg: str) -> list[tuple[str, str]]:
    root = ET.parse(SRC / pkg / 'package.xml').getroot()
    tags = ('depend', 'build_depend', 'build_export_depend', 'buildtool_depend',
            'buildtool_export_depend', 'exec_depend', 'test_depend', 'doc_depend')
    return [(t, e.text.strip()) for t in tags for e in root.findall(t)]


def _pins(path: Path) -> dict[str, str]:
    """name -> version of every `name[extras]==version` line; other lines are refused."""
    pins = {}
    for line in path.read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r'([A-Za-z0-9][A-Za-z0-9._-]*)(\[[^\]]*\])?==([^\s;]+)', line)
        assert m, f'{path.name}: {line!r} is not pinned as name==version'
        pins[_norm(m.group(1))] = m.group(3)
    return pins


def _ros_params_sections(data) -> list[str]:
    """Node keys (with namespaces joined) of a ROS 2 params file; [] if it is not one."""
    out = []

    def walk(d, prefix):
        for k, v in d.items():
            if not isinstance(v, dict):
                continue
            if 'ros__parameters' in v:
                out.append(prefix + '/' + str(k).lstrip('/'))
            else:
                walk(v, prefix + '/' + str(k).strip('/'))
    if isinstance(data, dict):
        walk(data, '')
    return out


def _node_pattern(key: str) -> re.Pattern:
    """A params-file node key (wildcards * and **) against a node's fully qualified name."""
    return _glob_regex('/' + key.lstrip('/'))


def _is_wildcard(key: str) -> bool:
    """A section for any node (``/**``); ``/**/maglev_plant`` names one node in any namespace."""
    return '*' in key.rstrip('/').rsplit('/', 1)[-1]


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope='module')
def dockerfile() -> Dockerfile:
    return Dockerfile(DOCKERFILE)


@pytest.fixture(scope='module')
def compose_raw() -> dict:
    data = yaml.safe_load(COMPOSE.read_text())   # resolves the anchors and << merges
    assert isinstance(data, dict) and isinstance(data.get('services'), dict)
    return data


@pytest.fixture(scope='module')
def compose(compose_raw) -> dict:
    """compose.yaml with every variable at its default (an empty environment)."""
    return _interpolate(compose_raw)


@pytest.fixture(scope='module')
def pip_pins() -> dict[str, str]:
    return _pins(PIP_FILE)


# --------------------------------------------------------------------------- Dockerfile
def test_from_official_ros_jazzy_image(dockerfile):
    assert dockerfile.froms, 'no FROM'
    m = re.fullmatch(r'ros:\$\{?(\w+)\}?', dockerfile.froms[0])
    assert m, f'FROM {dockerfile.froms[0]}: expected ros:${{ARG}}'
    default = dockerfile.pre_from_args.get(m.group(1))
    assert default and default.startswith('jazzy'), (
        f'ARG {m.group(1)} must default to a jazzy tag, got {default!r}')


def test_copy_sources_exist_in_build_context(dockerfile):
    assert dockerfile.copies
    for c in dockerfile.copies:
        assert not any(f.startswith('--from') for f in c['flags']), c
        for s in c['srcs']:
            assert not os.path.isabs(s) and '..' not in PurePosixPath(s).parts, (
                f'COPY {s}: sources are relative to the build context (the repo root)')
            assert (REPO / s).exists(), f'COPY {s}: no {s} in the repository root'


def test_copied_files_pass_the_dockerignore(dockerfile):
    rules = _ignore_rules(DOCKERIGNORE)
    for c in dockerfile.copies:
        for s in c['srcs']:
            src = REPO / s
            rels = [s.rstrip('/')]
            if src.is_dir():
                for dirpath, dirnames, filenames in os.walk(src):
                    for name in dirnames + filenames:
                        rels.append(str(Path(dirpath, name).relative_to(REPO)))
            kept = [r for r in rels if not _is_artefact(r)]
            assert kept
            dropped = [r for r in kept if _excluded(r, rules)]
            assert not dropped, f'{DOCKERIGNORE.name} drops files the Dockerfile copies: {dropped[:5]}'


@pytest.mark.parametrize('path', ['.venv', '.venv/bin/python', '.git', 'ros2_ws/build',
                                  'ros2_ws/install', 'ros2_ws/log', 'out', 'tests',
                                  'src/maglev_sim/maglev_sim/__pycache__/x.cpython-312.pyc'])
def test_dockerignore_keeps_the_context_small(path):
    assert _excluded(path, _ignore_rules(DOCKERIGNORE)), f'{path} would be sent to the builder'


def test_rosdep_installs_from_the_copied_manifests(dockerfile):
    idx, run, workdir = dockerfile.run_index('rosdep install')
    toks = shlex.split(run[run.index('rosdep install'):].split('&&')[0])
    for flag in ('--from-paths', '--ignore-src', '-y'):
        assert flag in toks, f'rosdep install without {flag}'
    src_dir = PurePosixPath(workdir) / toks[toks.index('--from-paths') + 1]
    pos = run.index('rosdep install')
    for step in ('apt-get update', 'rosdep update'):
        assert step in run and run.index(step) < pos, f'{step} must precede rosdep install'
    for pkg in PACKAGES:
        manifest = str(src_dir / pkg / 'package.xml')
        assert dockerfile.container_to_repo(manifest, before=idx) == SRC / pkg / 'package.xml', (
            f'{manifest} is not in the image (from src/{pkg}) when rosdep install runs')


def test_pip_installs_the_requirements_file(dockerfile):
    c = dockerfile.copy_of('docker/requirements-pip.txt')
    dest = c['dest'] + ('/requirements-pip.txt' if c['dest_is_dir'] else '')
    idx, run, _ = dockerfile.run_index('pip install')
    assert c['index'] < idx
    toks = shlex.split(run[run.index('pip install'):].split('&&')[0])
    assert '--break-system-packages' in toks, 'noble (PEP 668) needs --break-system-packages'
    assert '-r' in toks and toks[toks.index('-r') + 1] == dest, f'pip install -r {dest} expected'
    rosdep_idx, _, _ = dockerfile.run_index('rosdep install')
    assert rosdep_idx <= idx, 'apt packages first, so pip sees (and keeps) them'


def test_colcon_builds_the_copied_workspace_with_ros_sourced(dockerfile):
    idx, run, workdir = dockerfile.run_index('colcon build')
    assert workdir == '/ws'
    m = re.search(r'(?:source|\.)\s+"?/opt/ros/(\$\{?ROS_DISTRO\}?|jazzy)/setup\.bash', run)
    assert m and m.start() < run.index('colcon build'), 'source /opt/ros/.../setup.bash first'
    for container, repo in (('/ws/src/maglev_sim/setup.py', SRC / 'maglev_sim' / 'setup.py'),
                            ('/ws/config/maglev_params.yaml', REPO / 'config' / 'maglev_params.yaml')):
        assert dockerfile.container_to_repo(container, before=idx) == repo, (
            f'{container} is not in the image (from {repo.relative_to(REPO)}) when colcon builds')
    # src/maglev_bringup/config -> ../../config must land on the copied config directory
    link = SRC / 'maglev_bringup' / 'config'
    if link.is_symlink():
        target = PurePosixPath('/ws/src/maglev_bringup') / os.readlink(link)
        assert os.path.normpath(str(target)) == '/ws/config'


def test_entrypoint_is_the_copied_script(dockerfile):
    c = dockerfile.copy_of('docker/entrypoint.sh')
    dest = c['dest'] + ('/entrypoint.sh' if c['dest_is_dir'] else '')
    assert dockerfile.entrypoint and dockerfile.entrypoint[0] == dest
    assert c['index'] < max(i for i, (kw, _) in enumerate(dockerfile.instructions)
                            if kw == 'ENTRYPOINT')


# --------------------------------------------------------------------------- entrypoint
def test_entrypoint_file():
    assert ENTRYPOINT.is_file()
    assert os.access(ENTRYPOINT, os.X_OK), 'docker/entrypoint.sh is not executable'
    text = ENTRYPOINT.read_text()
    assert re.match(r'#!\s*/(usr/)?bin/(env +)?bash\b', text), 'no bash shebang'
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.strip().startswith('#')]
    assert lines[-1] == 'exec "$@"', 'the last command must be exec "$@"'
    assert re.search(r'/opt/ros/\$\{ROS_DISTRO(:-jazzy)?\}/setup\.bash', text)
    assert '/ws/install/setup.bash' in text


def _fake_setups(tmp_path: Path) -> dict:
    ros = tmp_path / 'ros_setup.bash'
    ros.write_text('export FAKE_ROS=sourced\n')
    ws = tmp_path / 'ws_setup.bash'
    ws.write_text('export FAKE_WS="after:${FAKE_ROS:-nothing}"\n')
    return {'PATH': os.environ.get('PATH', '/usr/bin:/bin'), 'ROS_DISTRO': 'jazzy',
            'MAGLEV_ROS_SETUP': str(ros), 'MAGLEV_WS_SETUP': str(ws)}


PROBE = ['sh', '-c', 'printf "%s\\n" "$$" "$FAKE_ROS" "$FAKE_WS" '
                     '"$ROS_AUTOMATIC_DISCOVERY_RANGE" "$1"', 'probe', 'one arg']


@pytest.mark.parametrize('given,expected', [(None, 'LOCALHOST'), ('', 'LOCALHOST'),
                                            ('SUBNET', 'SUBNET')])
def test_entrypoint_sources_sets_discovery_and_execs(tmp_path, given, expected):
    env = _fake_setups(tmp_path)
    if given is not None:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = given
    p = subprocess.Popen([str(ENTRYPOINT), *PROBE], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    out, err = p.communicate(timeout=10)
    assert p.returncode == 0, err
    pid, ros, ws, rng, arg = out.splitlines()
    assert int(pid) == p.pid, 'the command must replace the entrypoint (exec), not be its child'
    assert (ros, ws) == ('sourced', 'after:sourced'), 'both setup scripts, ROS first'
    assert rng == expected
    assert arg == 'one arg', 'arguments must pass through unsplit ("$@")'


def test_entrypoint_fails_without_a_setup_script(tmp_path):
    env = _fake_setups(tmp_path)
    env['MAGLEV_WS_SETUP'] = str(tmp_path / 'missing.bash')
    r = subprocess.run([str(ENTRYPOINT), 'echo', 'ran'], env=env, capture_output=True,
                       text=True, timeout=10)
    assert r.returncode != 0 and 'ran' not in r.stdout


def test_entrypoint_without_command_runs_bash(tmp_path):
    r = subprocess.run([str(ENTRYPOINT)], env=_fake_setups(tmp_path), capture_output=True,
                       text=True, timeout=10, input='echo "$FAKE_WS $ROS_AUTOMATIC_DISCOVERY_RANGE"\n')
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == 'after:sourced LOCALHOST'


# --------------------------------------------------------------------------- dependencies
@pytest.mark.parametrize('pkg', PACKAGES)
def test_package_xml_dependencies_have_a_source(pkg, pip_pins):
    deps = _package_deps(pkg)
    assert deps
    unknown = [(tag, d) for tag, d in deps
               if d not in PACKAGES and d not in KNOWN_ROSDEP_KEYS and _norm(d) not in pip_pins]
    assert not unknown, (f'src/{pkg}/package.xml: {unknown} are neither workspace packages, '
                         'known rosdep keys (tests/test_docker.py) nor in docker/requirements-pip.txt')


def _imports() -> dict[str, set[str]]:
    """Top-level module -> files importing it (absolute imports, nested ones included)."""
    mods: dict[str, set[str]] = {}
    for path in sorted(SRC.rglob('*.py')):
        rel = str(path.relative_to(REPO))
        for node in ast.walk(ast.parse(path.read_text(), filename=rel)):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for n in names:
                mods.setdefault(n.split('.')[0], set()).add(rel)
    return mods


def test_every_import_of_the_sources_is_provided_in_the_image(pip_pins):
    declared = {d for pkg in PACKAGES for _, d in _package_deps(pkg)}
    in_image = declared | IN_BASE_IMAGE
    key_of = {**{m: k for k, m in SYSTEM_KEY_IMPORTS.items()}, **{k: k for k in ROS_PACKAGE_KEYS}}
    mods = _imports()
    assert {'rclpy', 'numpy', 'yaml'} <= set(mods), 'the import scan found too little'
    missing = {}
    for mod, files in mods.items():
        if mod in REMOVED_IN_PY312:
            missing[mod] = ('removed in Python 3.12', sorted(files))
        elif mod in sys.stdlib_module_names or mod in PACKAGES:
            continue
        elif key_of.get(mod) in in_image:
            continue
        elif _norm(IMPORT_TO_DIST.get(mod, mod)) in pip_pins:
            continue
        else:
            missing[mod] = (key_of.get(mod, 'no rosdep key known'), sorted(files))
    assert not missing, f'imported but not installed in the image: {missing}'


def test_pip_file_pins_match_requirements(pip_pins):
    assert pip_pins, 'docker/requirements-pip.txt lists nothing'
    reqs = _pins(REPO / 'requirements.txt')
    for dist, version in pip_pins.items():
        assert dist not in APT_PYTHON_DISTS, f'{dist} comes from apt (rosdep); pip must not replace it'
        assert not dist.startswith('ros-'), f'{dist}: ROS packages come from apt in the image'
        if dist in reqs:
            assert version == reqs[dist], f'{dist}=={version}, requirements.txt pins {reqs[dist]}'
        else:   # not pinned there: the version of the known-good venv install
            try:
                installed = metadata.version(dist)
            except metadata.PackageNotFoundError:
                continue
            assert version == installed, f'{dist}=={version}, the venv has {installed}'


# --------------------------------------------------------------------------- compose
def test_compose_services_and_build(compose, dockerfile):
    services = compose['services']
    assert set(SERVICES) <= set(services), f'missing: {set(SERVICES) - set(services)}'
    for name in SERVICES:
        svc = services[name]
        build = svc.get('build')
        assert isinstance(build, dict), f'{name}: no build section'
        context = (COMPOSE.parent / build['context']).resolve()
        assert context == REPO, f'{name}: build context {context}, expected the repo root'
        assert (context / build['dockerfile']).resolve() == DOCKERFILE.resolve(), name
        undeclared = set(build.get('args') or {}) - set(dockerfile.pre_from_args)
        assert not undeclared, f'{name}: build args {undeclared} are no ARG of the Dockerfile'
    assert len({str(services[n].get('image')) for n in SERVICES}) == 1, 'one image for all'


@pytest.mark.parametrize('service', SERVICES)
def test_compose_command_runs_a_console_script(compose, service):
    cmd = _command(compose['services'][service])
    assert cmd[:2] == ['ros2', 'run'] and len(cmd) >= 4, f'{service}: {cmd}'
    pkg, exe = cmd[2], cmd[3]
    assert pkg in PACKAGES, f'{service}: {pkg} is no workspace package'
    scripts = _console_scripts(pkg)
    assert exe in scripts, f'{service}: {pkg} has no console script {exe!r} (has {sorted(scripts)})'


def _params_file(dockerfile, container_path: str) -> Path:
    assert container_path.startswith('/ws/config/'), f'{container_path}: not under /ws/config'
    repo = dockerfile.container_to_repo(container_path)
    assert repo is not None, f'{container_path}: no COPY puts it in the image'
    assert repo == REPO / 'config' / container_path[len('/ws/config/'):]
    assert repo.is_file(), f'{container_path}: no {repo.relative_to(REPO)}'
    return repo


def test_compose_params_files_exist_and_name_the_nodes(compose, dockerfile):
    claimed: dict[Path, set[str]] = {}
    nodes = []
    for name in SERVICES:
        ra = _ros_args(_command(compose['services'][name]))
        assert ra['node'], f'{name}: no -r __node:=NAME'
        nodes.append(ra['node'])
        for f in ra['params_files']:
            path = _params_file(dockerfile, f)
            sections = _ros_params_sections(yaml.safe_load(path.read_text()))
            if not sections:
                continue    # not a ROS params file
            fqn = '/' + ra['node']
            hits = [s for s in sections if _node_pattern(s).match(fqn)]
            assert hits, f'{name}: node {ra["node"]} has no section in {path.name} ({sections})'
            claimed.setdefault(path, set()).update(s for s in hits if not _is_wildcard(s))
            claimed.setdefault(path, set())
    assert len(set(nodes)) == len(nodes), f'duplicate node names: {nodes}'
    assert claimed, 'no service uses a params file'
    for path, used in claimed.items():
        explicit = {s for s in _ros_params_sections(yaml.safe_load(path.read_text()))
                    if not _is_wildcard(s)}
        assert explicit <= used, (f'{path.name}: sections {sorted(explicit - used)} are used by no '
                                  'service (node name misspelt?)')


def test_compose_controllers_one_per_frame(compose):
    for j in range(1, 5):
        ra = _ros_args(_command(compose['services'][f'controller{j}']))
        assert _command(compose['services'][f'controller{j}'])[2:4] == ['maglev_controller', 'pd']
        assert ra['params'].get('frame') == j, f'controller{j}: frame parameter {ra["params"]}'
        assert ra['node'] == f'maglev_pd_frame{j}'


def test_compose_one_ros_domain(compose_raw, compose):
    raw = {n: _environment(compose_raw['services'][n]).get('ROS_DOMAIN_ID') for n in SERVICES}
    assert len(set(raw.values())) == 1, f'ROS_DOMAIN_ID differs: {raw}'
    value = next(iter(raw.values()))
    assert value and re.fullmatch(r'\$\{ROS_DOMAIN_ID:-\d+\}', value), (
        f'ROS_DOMAIN_ID {value!r}: expected ${{ROS_DOMAIN_ID:-N}} (environment, with a default)')
    resolved = _environment(compose['services']['plant'])['ROS_DOMAIN_ID']
    assert 0 <= int(resolved) <= 101
    assert _interpolate(value, {'ROS_DOMAIN_ID': '7'}) == '7'


def test_compose_network_lets_fast_dds_discover(compose):
    modes = {n: (compose['services'][n].get('network_mode'), compose['services'][n].get('ipc'),
                 _environment(compose['services'][n]).get('ROS_AUTOMATIC_DISCOVERY_RANGE'))
             for n in SERVICES}
    assert len(set(modes.values())) == 1, f'services differ in network setup: {modes}'
    network, ipc, rng = next(iter(modes.values()))
    if network == 'host':
        # one network stack: LOCALHOST reaches every container; Fast DDS then uses shared
        # memory, which needs the shared IPC namespace
        assert ipc == 'host', 'network_mode host needs ipc: host for Fast DDS shared memory'
        assert rng in (None, 'LOCALHOST', 'SUBNET')
    else:
        # separate network stacks: their loopbacks differ, LOCALHOST would isolate each one
        assert rng == 'SUBNET', f'containers on a bridge network need SUBNET discovery, got {rng}'


def test_compose_stop_reaches_the_node(compose):
    for name in SERVICES:
        svc = compose['services'][name]
        assert svc.get('init') is True, f'{name}: init: true (ros2 run is no init process)'
        assert svc.get('stop_signal') == 'SIGINT', f'{name}: nodes shut down cleanly on SIGINT'
        assert _environment(svc).get('TINI_KILL_PROCESS_GROUP'), (
            f'{name}: the stop signal must reach the node, not only ros2 run')


def test_compose_plant_starts_after_the_others(compose):
    deps = list(compose['services']['plant'].get('depends_on') or [])   # list or mapping
    assert set(SERVICES) - {'plant'} <= set(deps)


def test_compose_recorder_writes_to_a_volume(compose):
    svc = compose['services']['recorder']
    ra = _ros_args(_command(svc))
    output = ra['params'].get('output')
    assert isinstance(output, str) and output.startswith('/'), f'output {output!r}'
    targets = []
    for v in svc.get('volumes') or []:
        if isinstance(v, dict):
            targets.append(v['target'])
        else:
            parts = v.split(':')
            assert len(parts) >= 2, f'volume {v!r} has no target'
            targets.append(parts[1])
    out = PurePosixPath(output)
    if output.endswith('/'):
        # "DIR/": the recorder makes a new bag maglev_<date-time> inside DIR
        assert any(PurePosixPath(t) == out or PurePosixPath(t) in out.parents for t in targets), (
            f'recorder output {output} is not a mounted volume or under one ({targets})')
    else:
        assert any(PurePosixPath(t) in out.parents for t in targets), (
            f'recorder output {output} is not under a mounted volume ({targets})')
        assert out.name, 'the bag directory needs a name of its own'
