from setuptools import find_packages, setup

package_name = 'node_runtime'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    description='Shared rclpy runtime: run_node (clean Ctrl-C/SIGTERM, one-line errors), '
                'declared parameters with ranges, the lean spinner',
    license='Apache-2.0',
)
