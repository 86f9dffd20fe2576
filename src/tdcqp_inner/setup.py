from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'tdcqp_inner'


def share(subdir, pattern='*'):
    """Install every file matching src/tdcqp_inner/<subdir>/<pattern> under share/tdcqp_inner/<subdir>."""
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
    description='Inner-loop laws of the paper (Sec. IV: none, TDC (11), TDC-QP (15) with ProxQP, INDI (13)), state estimator, and the ROS 2 node inner_node.',
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
            'inner_node = tdcqp_inner.inner_node:main'
        ],
    },
)
