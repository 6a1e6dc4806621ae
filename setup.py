"""ament_python build of the vsa_control ROS 2 package.

In a ROS 2 install ``colcon build`` runs this file; ``setup.cfg`` puts the console
scripts under ``lib/vsa_control`` so that ``ros2 run vsa_control <exe>`` finds them.
``scripts/env.sh`` runs the same install step into the project's virtual environment.
"""
from glob import glob

from setuptools import find_packages, setup

package_name = 'vsa_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['vsa_controller', 'vsa_controller.*',
                                    'vsa_plant_sim', 'vsa_plant_sim.*',
                                    'vsa_tools', 'vsa_tools.*',
                                    'vsa_shared', 'vsa_shared.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/rviz', glob('rviz/*.rviz')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='vsa_control maintainers',
    maintainer_email='maintainers@vsa-control.invalid',
    description='VSA motion and force control (Yao, Chan, Wang 1994) for ROS 2 Jazzy',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'vsa_controller = vsa_controller.node:main',
            'vsa_plant_sim = vsa_plant_sim.node:main',
            'vsa_recorder = vsa_tools.recorder:main',
            'vsa_launch = vsa_tools.launch:main',
            'vsa_report = vsa_tools.report:main',
            'vsa_fast_run = vsa_tools.fast_run:main',
            'vsa_visualizer = vsa_tools.visualizer:main',
            'vsa_monte_carlo = vsa_tools.monte_carlo:main',
        ],
    },
)
