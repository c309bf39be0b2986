"""Packaging of adaptive_pd as an ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'adaptive_pd'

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
    description=('Adaptive pole-placement PD position controller with Coulomb friction '
                 'compensation, switched to identified gains.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'controller = adaptive_pd.node:main',
            'adaptive_loop = adaptive_pd.adaptive_loop:main',
        ],
    },
)
