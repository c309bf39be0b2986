"""Packaging of dc_motor_testing as an ament_python package."""

from setuptools import find_packages, setup

package_name = 'dc_motor_testing'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='DC motor adaptive control maintainers',
    maintainer_email='maintainers@dc-motor-adaptive.dev',
    description=('Test helpers of the DC motor graph (pytest fixtures for rclpy contexts, '
                 'executors and nodes); a test dependency only.'),
    license='Apache-2.0',
)
