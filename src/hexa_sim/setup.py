from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'hexa_sim'


def share(subdir, pattern='*'):
    """Install every file matching src/hexa_sim/<subdir>/<pattern> under share/hexa_sim/<subdir>."""
    files = [f for f in glob(f'{subdir}/{pattern}') if not f.endswith('/')]
    return (f'share/{PACKAGE}/{subdir}', files)


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        share('config', '*.yaml'),
        share('config/scenarios', '*.yaml'),
        share('launch', '*.py'),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},    # colcon test: pytest over test/
    zip_safe=True,
    maintainer='tdcqp developers',
    maintainer_email='dev@tdcqp.org',
    description='MuJoCo simulator of a fully-actuated tilted hexarotor (HexaSim, ROS-free) and its ROS 2 node sim_node.',
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
            'sim_node = hexa_sim.sim_node:main'
        ],
    },
)
