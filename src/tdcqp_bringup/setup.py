from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'tdcqp_bringup'


def share(subdir, pattern='*'):
    """Install every file matching src/tdcqp_bringup/<subdir>/<pattern> under share/tdcqp_bringup/<subdir>."""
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
        share('config', '*.xml'),
        share('config/scenarios', '*.yaml'),
        share('config/sweeps', '*.yaml'),
        share('config/vehicles', '*.yaml'),
        share('launch', '*.py'),
        share('models', '*.xml'),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},    # colcon test: pytest over test/
    zip_safe=True,
    maintainer='tdcqp developers',
    maintainer_email='dev@tdcqp.org',
    description='Launcher, launch file, scenarios, bag recorder and report of tdcqp.',
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
            'tdcqp = tdcqp_bringup.cli:main',
            'vehicle = tdcqp_bringup.vehicle:main'
        ],
    },
)
