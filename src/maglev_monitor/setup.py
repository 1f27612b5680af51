"""ament_python packaging for maglev_monitor."""
from setuptools import find_packages, setup

package_name = 'maglev_monitor'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='maglev developers',
    maintainer_email='maglev@example.com',
    description='Monitoring, diagnostics and plotting for the maglev simulation.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'monitor = maglev_monitor.monitor_node:main',
            'live_view = maglev_monitor.live_view_node:main',
            # the log's nodes live beside its format (maglev_log.nodes); installed here too under
            # the names users know (ros2 run maglev_monitor recorder|replay)
            'recorder = maglev_log.nodes.recorder_node:main',
            'replay = maglev_log.nodes.replay_node:main',
        ],
    },
)
