"""ament_python build script for uavbc_ros."""

from glob import glob

from setuptools import Extension, find_packages, setup

PACKAGE_NAME = 'uavbc_ros'

# Every node executable: name -> module:function.  The names are what
# `ros2 run uavbc_ros <name>` and the mission runner start.
NODE_ENTRY_POINTS = {
    'recorder': 'uavbc_ros.nodes.recorder_node:main',
    'planner': 'uavbc_ros.nodes.planner_node:main',
    'backscatter_controller': 'uavbc_ros.nodes.backscatter_controller:main',
    'channel_sim': 'uavbc_ros.nodes.channel_sim:main',
    'vehicle_sim': 'uavbc_ros.nodes.vehicle_sim:main',
    'setpoint_bridge': 'uavbc_ros.nodes.setpoint_bridge:main',
}

# The structured interior-point solver of the SCA steps and the evaluation of line-search
# candidates (uavbc_ros/core/slot_ipm.py and candidate.py load it with ctypes; plain C99,
# the Python API only for an empty module init; the C API is in slot_ipm.h and
# plan_candidate.h).  Without a C compiler the build still succeeds: the planner then
# falls back to Clarabel and to numpy (optional).
SLOT_IPM = Extension('uavbc_ros.core._slot_ipm',
                     sources=['uavbc_ros/core/_slot_ipm.c', 'uavbc_ros/core/_plan_candidate.c'],
                     depends=['uavbc_ros/core/slot_ipm.h', 'uavbc_ros/core/plan_candidate.h'],
                     define_macros=[('SLOT_IPM_PYTHON_MODULE', '1')],
                     # -O3 without vectorisation: the fastest plans of -O2 / -O3 with and
                     # without it; no -ffast-math or -march: both change the rounding, hence
                     # the plans
                     extra_compile_args=['-O3', '-fno-tree-vectorize'], libraries=['m'],
                     optional=True)

setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
        ('share/' + PACKAGE_NAME + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE_NAME + '/launch', glob('launch/*')),
    ],
    package_data={PACKAGE_NAME: ['data/*.yaml']},
    ext_modules=[SLOT_IPM],
    include_package_data=True,
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='uavbc_ros maintainers',
    maintainer_email='uavbc-maintainers@example.com',
    description='Planner and node set for a cache-assisted UAV backscatter relay.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'uavbc = uavbc_ros.cli:main',
        ] + ['{} = {}'.format(name, target) for name, target in NODE_ENTRY_POINTS.items()],
    },
)
