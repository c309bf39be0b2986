"""Packaging of algebraic_estimator as an ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'algebraic_estimator'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='DC motor adaptive control maintainers',
    maintainer_email='maintainers@dc-motor-adaptive.dev',
    description=('On-line algebraic, non-asymptotic identification of a DC motor: A, B, '
                 'Coulomb friction, velocity and acceleration.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'estimator = algebraic_estimator.node:main',
        ],
    },
)
