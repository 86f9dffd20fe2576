from setuptools import find_packages, setup

PACKAGE = 'tdcqp_bench'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},    # colcon test: pytest over test/
    zip_safe=True,
    maintainer='tdcqp developers',
    maintainer_email='dev@tdcqp.org',
    description='The budgets of tdcqp measured: tdcqp bench, the floor, the tick benches.',
    license='BSD-3-Clause',
    entry_points={
        # the launcher's subcommands of other packages (tdcqp_bringup.cli)
        'tdcqp.commands': ['bench = tdcqp_bench.bench:add_parser'],
    },
)
