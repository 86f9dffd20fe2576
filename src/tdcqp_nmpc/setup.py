from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'tdcqp_nmpc'


def share(subdir, pattern='*'):
    """Install every file matching src/tdcqp_nmpc/<subdir>/<pattern> under share/tdcqp_nmpc/<subdir>."""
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
        share('models', '*.xml'),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},    # colcon test: pytest over test/
    zip_safe=True,
    maintainer='tdcqp developers',
    maintainer_email='dev@tdcqp.org',
    description='NMPC outer loop of the paper (Sec. III) with casadi, ROS-free OCP and its ROS 2 node nmpc_node.',
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
            'nmpc_node = tdcqp_nmpc.nmpc_node:main'
        ],
    },
)
