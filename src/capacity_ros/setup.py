from setuptools import find_packages, setup

package_name = 'capacity_ros'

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
    description='ROS 2 nodes: per-arm force capacity at 40 Hz and dual-arm load sharing',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'capacity_node = capacity_ros.capacity_node:main',
            'load_sharing_node = capacity_ros.load_sharing_node:main',
            'polytope_markers = capacity_ros.polytope_markers:main',
            'pair_polytope_markers = capacity_ros.pair_polytope_markers:main',
            'posture_node = capacity_ros.posture_node:main',
        ],
    },
)
