"""ament_python packaging for maglev_log: MCAP logs, their reader and offline analysis (no rclpy),
and the recorder and replay nodes beside the format (maglev_log.nodes, the only rclpy code)."""
from setuptools import find_packages, setup

package_name = 'maglev_log'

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
    description='rosbag2-compatible MCAP logs of the maglev system and their analysis.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder = maglev_log.nodes.recorder_node:main',
            'replay = maglev_log.nodes.replay_node:main',
        ],
    },
)
