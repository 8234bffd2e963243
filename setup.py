"""ament_python setup for mrac_altitude."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'mrac_altitude'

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
        'console_scripts': [
            'simulate = mrac_altitude.tools.simulate:main',
            'plant = mrac_altitude.nodes.plant:main',
            'baseline = mrac_altitude.nodes.baseline:main',
            'augmenter = mrac_altitude.nodes.augmenter:main',
            'recorder = mrac_altitude.nodes.recorder:main',
            'loop = mrac_altitude.nodes.loop:main',
            'analyze = mrac_altitude.tools.analyze:main',
            'bringup = mrac_altitude.tools.bringup:main',
            'demo = mrac_altitude.tools.demo:main',
            'campaign = mrac_altitude.tools.campaign:main',
            'recover = mrac_altitude.tools.recover:main',
        ],
    },
)
