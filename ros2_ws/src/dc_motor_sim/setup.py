"""Packaging of dc_motor_sim as an ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'dc_motor_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='DC motor adaptive control maintainers',
    maintainer_email='maintainers@dc-motor-adaptive.dev',
    description=('Simulated DC motor with an amplifier and an encoder (Mamani, Becedas, '
                 'Feliu-Batlle), stepped in lock-step or in real time.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'motor_sim = dc_motor_sim.node:main',
        ],
    },
)
