from setuptools import find_packages, setup

package_name = 'capacity_maps'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'pyyaml', 'xarray', 'h5netcdf', 'h5py', 'distributed', 'tqdm', 'numba',
                      'coal', 'pin', 'mujoco', 'matplotlib', 'scikit-image'],
    zip_safe=True,
    description='Off-line capacity maps of the dual-arm cell on Dask: carriable mass over object poses, '
                'operator paths inside the carriable region, base placement',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'capacity_map = capacity_maps.executables:capacity_map',
        ],
    },
)
