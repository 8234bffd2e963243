"""ament_python setup for mrac_altitude."""

from glob import glob
import importlib.util
import os

from setuptools import find_packages, setup

package_name = 'mrac_altitude'


def console_scripts() -> list:
    """Return the console scripts of the one table of executables (imports no rclpy)."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), package_name,
                        'executables.py')
    spec = importlib.util.spec_from_file_location('mrac_altitude_executables', path)
    table = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(table)
    return table.console_scripts()


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + package_name + '/config/campaigns', glob('config/campaigns/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='mrac_altitude developers',
    maintainer_email='mrac-altitude@example.com',
    description='MRAC observer-based augmentation of a multirotor altitude loop.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': console_scripts(),
    },
)
