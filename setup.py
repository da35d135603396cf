"""ament_python package adaptive_control (works with colcon and with plain pip)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'adaptive_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['adaptive_control', 'adaptive_control.*',
                                    'sim_plant', 'sim_plant.*']),
    # the shipped inertial-only URDFs (looked up next to the code: adaptive_control.robots)
    package_data={'adaptive_control.robots': ['data/*.urdf']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config/foxglove', glob('config/foxglove/*.json')),
    ],
    python_requires='>=3.10',
    install_requires=['numpy', 'scipy', 'pyyaml', 'matplotlib', 'mcap', 'mcap-ros2-support'],
    zip_safe=False,
    maintainer='adaptive_control developers',
    maintainer_email='adaptive-control@example.org',
    description='Adaptive control of robot arms (Arteaga-Tang 2002) as a ROS 2 package',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'adaptive-control = adaptive_control.cli:main',
            'controller = adaptive_control.entry:controller',
            'sim_plant = adaptive_control.entry:sim_plant',
            'composed = adaptive_control.entry:composed',
            'recorder = adaptive_control.entry:recorder',
            'replay = adaptive_control.entry:replay',
            'foxglove_bridge = adaptive_control.entry:foxglove_bridge',
        ],
    },
)
