from setuptools import find_packages, setup

package_name = 'dual_arm_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'mujoco', 'numba', 'pyyaml'],
    zip_safe=True,
    description='MuJoCo simulation of two torque-controlled Panda arms carrying a load: the robot (it imports neither '
                'the nodes nor the experiment)',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'dual_panda_sim = dual_arm_sim.executables:dual_panda_sim',
        ],
    },
)
