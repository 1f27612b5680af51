"""ament_python packaging for maglev_bringup (launch, config, maglev run, the maglev CLI)."""
import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'maglev_bringup'


def tree_data_files(top, dest_root):
    """Map every file under `top` (recursively) to share/<pkg>/<top>/<subdir>.

    `top` may be a symlink (config -> ../../config).
    """
    by_dir = {}
    for path in sorted(glob(os.path.join(top, '**', '*'), recursive=True)):
        if os.path.isfile(path):
            rel_dir = os.path.relpath(os.path.dirname(path), '.')
            by_dir.setdefault(rel_dir, []).append(path)
    return [(os.path.join(dest_root, rel_dir), files)
            for rel_dir, files in sorted(by_dir.items())]


share = os.path.join('share', package_name)
data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    (share, ['package.xml']),
    (os.path.join(share, 'launch'), sorted(glob(os.path.join('launch', '*.launch.py')))),
]
data_files += tree_data_files('config', share)

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=data_files,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='maglev developers',
    maintainer_email='maglev@example.com',
    description='Bring-up of the maglev system: launch, configuration, maglev run and the CLI.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'maglev = maglev_bringup.cli:main',
            'loop = maglev_bringup.loop_node:main',
        ],
    },
)
