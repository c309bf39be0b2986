"""Packaging of dc_motor_bringup as an ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'dc_motor_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.xml')),
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='DC motor adaptive control maintainers',
    maintainer_email='maintainers@dc-motor-adaptive.dev',
    description=('Bring-up and tools of the DC motor graph: the closed-loop bring-up and its '
                 'rosbag2 recorder, the offline review, the recording player and identify.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bringup = dc_motor_bringup.bringup:main',
            'review = dc_motor_bringup.review:main',
            'player = dc_motor_bringup.player:main',
            'identify = dc_motor_bringup.identify:main',
        ],
    },
)
