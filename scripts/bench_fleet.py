#!/usr/bin/env python3
"""Fleet benchmark (issue 21): the same as ``uavbc bench --fleet``.

Options: ``--seeds 10 --slots 40 --sizes 1,2,3,4 --png docs/img/fleet_gain.png``.
"""

from uavbc_ros.commands.bench_fleet import main

if __name__ == '__main__':
    main()
