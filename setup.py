"""Install tire_shell_ros as an ament_python package (colcon) or into a plain venv (pip)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'tire_shell_ros'


def data_tree(folder):
    """List (install_dir, [files]) pairs for every file below ``folder``, keeping sub-folders."""
    pairs = []
    for root, _dirs, files in os.walk(folder):
        if files:
            pairs.append((os.path.join('share', package_name, root),
                          [os.path.join(root, name) for name in sorted(files)]))
    return pairs


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ] + data_tree('config') + data_tree('bags'),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='tire_shell_ros developers',
    maintainer_email='tire-shell-ros@example.com',
    description='Rolling-tire state from the cylindrical shell analog, with MCAP bag tools.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'tire-shell = tire_shell_ros.cli.main:main',
            'tire_shell_node = tire_shell_ros.node.tire_shell_node:main',
            'tire_shell_wheels = tire_shell_ros.node.wheels:main',
            'tire_shell_record = tire_shell_ros.ros.record:main',
            'tire_shell_play = tire_shell_ros.ros.play:main',
            'tire_shell_monitor = tire_shell_ros.ros.monitor:main',
            'tire_shell_sim = tire_shell_ros.sim.sim_node:main',
        ],
    },
)
