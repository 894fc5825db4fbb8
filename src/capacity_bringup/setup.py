from setuptools import find_packages, setup

package_name = 'capacity_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'pin', 'mujoco', 'pyyaml', 'matplotlib', 'rosbags', 'imageio',
                      'imageio-ffmpeg', 'pillow', 'pyopengl'],
    zip_safe=True,
    description='The dual-arm experiment: orchestration, bag recording/replay, analysis, plots, video, '
                'capacity checks',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'run_experiment = capacity_bringup.executables:run_experiment',
            'capacity_check = capacity_bringup.executables:capacity_check',
            'bag_recorder = capacity_bringup.executables:bag_recorder',
            'replay = capacity_bringup.executables:replay',
            'plot_run = capacity_bringup.executables:plot_run',
            'plot_polytopes = capacity_bringup.executables:plot_polytopes',
            'render_run = capacity_bringup.executables:render_run',
            'max_mass = capacity_bringup.executables:max_mass',
            'compose = capacity_bringup.executables:compose',
        ],
    },
)
