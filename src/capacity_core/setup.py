from setuptools import find_packages, setup

package_name = 'capacity_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'highspy', 'numba', 'pin', 'pyyaml'],
    zip_safe=True,
    description='Force polytopes and residual force capacity of serial arms (Skuric, Padois, Daney, ICRA 2021): '
                'pure Python, no ROS',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
