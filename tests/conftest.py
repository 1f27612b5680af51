"""Shared pytest setup.

At import (before any test can start a ROS node) keep ROS discovery on this
machine and give this pytest process its own ROS domain, so parallel runs and
other sessions on the same host don't see each other's topics. Values the
user already set are kept.
"""
import itertools
import os
import signal
from pathlib import Path

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
if not os.environ.get('ROS_DOMAIN_ID'):
    # 1..100: avoids the default domain 0 and stays well inside the valid range.
    os.environ['ROS_DOMAIN_ID'] = str(os.getpid() % 100 + 1)
# the session's domain, the start of its per-test domains (the same in every xdist worker when the
# user set ROS_DOMAIN_ID; each worker then takes its own share of the range)
os.environ.setdefault('_MAGLEV_SESSION_DOMAIN', os.environ['ROS_DOMAIN_ID'])
_worker = os.environ.get('PYTEST_XDIST_WORKER', '')
if _worker.startswith('gw') and int(_worker[2:]):
    # a module fixture's nodes run in the worker's own session domain (the next ones after the
    # session's), never in another worker's
    os.environ['ROS_DOMAIN_ID'] = str(1 + (int(os.environ['_MAGLEV_SESSION_DOMAIN']) - 1 + int(_worker[2:])) % 100)

# Tests send SIGINT to the processes they start, as a user's Ctrl-C would. A test run started
# in the background of a shell without job control inherits SIGINT ignored, and so would every
# process it starts (an ignored signal stays ignored across exec): take SIGINT back here, so the
# children start with the default disposition a terminal gives them.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

REPO_ROOT = Path(__file__).resolve().parent.parent

#: per-test ROS domains (101..230), counted from the session's domain
_TEST_DOMAINS = itertools.count()


@pytest.fixture(autouse=True)
def _own_ros_domain(request, monkeypatch):
    """Every ROS test runs in a domain of its own. A node that an earlier test killed (or that
    is still closing) stays in the DDS graph of its domain until its participant's lease ends,
    ~20 s: a test that counts node names or acknowledgements would otherwise meet it."""
    if request.node.get_closest_marker("ros") is None:
        yield
        return
    monkeypatch.setenv("ROS_DOMAIN_ID", str(_next_domain()))
    yield


def _next_domain() -> int:
    """The next test domain of this process: 101..230, counted from the session's domain; under
    pytest-xdist each of the W workers takes every W-th domain of the range (worker gwN those
    with index N mod W), so tests running side by side never share one."""
    base = int(os.environ["_MAGLEV_SESSION_DOMAIN"])
    k = next(_TEST_DOMAINS)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    count = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1)
    if worker.startswith("gw") and count > 1:
        n = int(worker[2:]) % count
        per = 130 // count
        return 101 + n + count * ((base + k) % per)
    return 101 + (base + k) % 130


@pytest.fixture(scope='session')
def repo_root() -> Path:
    """The repository root."""
    return REPO_ROOT


@pytest.fixture(scope='session')
def install_dir(repo_root: Path) -> Path:
    """The colcon install space, ros2_ws/install (made by `make setup`)."""
    return repo_root / 'ros2_ws' / 'install'
