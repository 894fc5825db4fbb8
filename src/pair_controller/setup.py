from setuptools import find_packages, setup

package_name = 'pair_controller'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
    ],
    install_requires=['setuptools', 'numpy', 'numba', 'pin', 'pyyaml'],
    zip_safe=True,
    description='The 1 kHz torque controller of a pair of torque-controlled arms sharing a load: robot state in, '
                'joint torques out (no ROS, no MuJoCo)',
    license='Apache-2.0',
)
