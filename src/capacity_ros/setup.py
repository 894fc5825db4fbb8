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
    install_requires=['setuptools', 'numpy', 'scipy', 'pin'],
    zip_safe=True,
    description='ROS 2 nodes: per-arm force capacity at 40 Hz and dual-arm load sharing',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'capacity_node = capacity_ros.executables:capacity_node',
            'load_sharing_node = capacity_ros.executables:load_sharing_node',
            'polytope_markers = capacity_ros.executables:polytope_markers',
            'pair_polytope_markers = capacity_ros.executables:pair_polytope_markers',
            'posture_node = capacity_ros.executables:posture_node',
        ],
    },
)
