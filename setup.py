"""ament_python set-up of pmeds_ros: executables go to lib/pmeds_ros, data to share/pmeds_ros."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'pmeds_ros'

# name -> module:function; each becomes <prefix>/lib/pmeds_ros/<name>, where `ros2 run` looks.
EXECUTABLES = {
    'recorder': 'pmeds_ros.nodes.recorder:main',
    'motor_driver': 'pmeds_ros.nodes.motor_driver:main',
    'gap_estimator': 'pmeds_ros.nodes.gap_estimator:main',
    'supervisor': 'pmeds_ros.nodes.supervisor:main',
    'physics_sim': 'pmeds_ros.nodes.physics_sim:main',
    'live_view': 'pmeds_ros.nodes.live_view:main',
    'edw_map': 'pmeds_ros.tools.edw_map:main',
    'bringup': 'pmeds_ros.tools.bringup:main',
    'scenario': 'pmeds_ros.tools.scenario:main',
    'report': 'pmeds_ros.tools.report:main',
    'teleop_keyboard': 'pmeds_ros.tools.teleop_keyboard:main',
    'campaign': 'pmeds_ros.campaign.cli:main',
}

if __name__ == '__main__':   # importable by tests for EXECUTABLES
    setup(
        name=PACKAGE,
        version='0.1.0',
        packages=find_packages(exclude=['test', 'test.*', 'bench']),
        data_files=[
            ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
            (f'share/{PACKAGE}', ['package.xml']),
            (f'share/{PACKAGE}/config', glob('config/*.yaml')),
            (f'share/{PACKAGE}/config/scenarios', glob('config/scenarios/*.yaml')),
            (f'share/{PACKAGE}/config/campaigns', glob('config/campaigns/*.yaml')),
            (f'share/{PACKAGE}/config/foxglove', glob('config/foxglove/*.json')),
            (f'share/{PACKAGE}/launch', glob('launch/*.py')),
        ],
        install_requires=['setuptools'],
        zip_safe=True,
        maintainer='pmeds_ros developers',
        maintainer_email='pmeds@example.com',
        description='ROS 2 software for the PMEDS maglev car',
        license='Apache-2.0',
        tests_require=['pytest'],
        entry_points={
            'console_scripts': [f'{name} = {target}' for name, target in EXECUTABLES.items()],
        },
    )
