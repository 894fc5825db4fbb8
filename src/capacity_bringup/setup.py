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
    install_requires=['setuptools', 'numpy', 'mujoco', 'pyyaml', 'matplotlib'],
    zip_safe=True,
    description='The dual-arm experiment: orchestration, bag recording/replay, analysis, plots, video, '
                'capacity checks and maps',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'run_experiment = capacity_bringup.experiment:main',
            'capacity_check = capacity_bringup.capacity_check:main',
            'bag_recorder = capacity_bringup.bag_recorder:main',
            'replay = capacity_bringup.replay:main',
            'plot_run = capacity_bringup.plot:main',
            'plot_polytopes = capacity_bringup.plot_polytopes:main',
            'render_run = capacity_bringup.render:main',
            'max_mass = capacity_bringup.max_mass:main',
            'capacity_map = capacity_bringup.capacity_map:main',
        ],
    },
)
