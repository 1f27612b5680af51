"""The npm side of the Foxglove checks (tests/foxglove: package.json, installed by ``make
setup``): ``node`` and the pinned packages a check needs, or a failure that says what to run."""
import shutil
from pathlib import Path

import pytest

FOXGLOVE = Path(__file__).resolve().parent / "foxglove"


def node_with(packages, what="the Foxglove check") -> str:
    """The ``node`` executable, once every package of ``packages`` is installed under
    tests/foxglove/node_modules (else the test fails naming what is missing and ``make setup``)."""
    node = shutil.which("node")
    missing = [p for p in packages if not (FOXGLOVE / "node_modules" / p / "package.json").is_file()]
    if node is None or missing:
        pytest.fail(f"{what} needs node and the npm packages of {FOXGLOVE / 'package.json'}"
                    f" ({'node not on PATH' if node is None else 'missing: ' + ', '.join(missing)}): "
                    "run `make setup`", pytrace=False)
    return node
