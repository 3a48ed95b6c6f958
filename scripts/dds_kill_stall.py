#!/usr/bin/env python3
"""Measure how long ``publish()`` blocks when a matched subscriber process is SIGKILLed.

A measurement script, not a test (docs/reliability.md, "Faults"): a publisher process
publishes ``std_msgs/Float64`` on ``--topics`` reliable keep-last-10 topics (the
controller's ``stream_qos``) at ``--rate-hz``; a subscriber process is started, matched,
left to receive for a random 0-0.6 s and SIGKILLed, ``--kills`` times (``--signal SIGINT``
for a clean exit instead).  The publisher reports every turn whose publish calls took
longer than 0.2 s.  Environment variables reach both processes, so the transport can be
chosen with ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` (the default is shared memory and UDP).

    .venv/bin/python scripts/dds_kill_stall.py --kills 30
"""

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time

STALL_S = 0.2


def qos():
    """Reliable, volatile, keep-last 10: ``uavbc_ros.nodes.qos.stream_qos``."""
    from uavbc_ros.nodes.qos import stream_qos
    return stream_qos()


def run_publisher(topics: int, rate_hz: float, duration_s: float) -> None:
    """Publish until ``duration_s`` (or SIGTERM); print one JSON line per stall."""
    import rclpy
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('stall_publisher')
    pubs = [node.create_publisher(Float64, 'stall_{}'.format(i), qos())
            for i in range(topics)]
    end = time.monotonic() + duration_s
    turns = 0
    try:
        while time.monotonic() < end:
            t0 = time.monotonic()
            for pub in pubs:
                pub.publish(Float64(data=float(turns)))
            took = time.monotonic() - t0
            if took > STALL_S:
                print(json.dumps({'stall_s': round(took, 3), 't': t0}), flush=True)
            turns += 1
            time.sleep(1.0 / rate_hz)
    except Exception:           # SIGTERM: rclpy's handler has shut the context down
        pass


def run_subscriber(topics: int) -> None:
    """Subscribe; print ``receiving`` once samples arrive; spin until killed."""
    import rclpy
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('stall_subscriber')
    got = [0]

    def count(_msg):
        got[0] += 1
    subs = [node.create_subscription(Float64, 'stall_{}'.format(i), count, qos())
            for i in range(topics)]
    said = False
    try:
        while subs:
            rclpy.spin_once(node, timeout_sec=0.1)
            if got[0] and not said:
                print('receiving', flush=True)
                said = True
    except (KeyboardInterrupt, Exception):     # the --signal SIGINT case
        pass


def main(argv=None) -> int:
    """Drive the publisher and the killed subscribers; print the stalls seen."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--kills', type=int, default=30, help='subscribers killed (default 30)')
    ap.add_argument('--topics', type=int, default=3, help='topics published (default 3)')
    ap.add_argument('--rate-hz', type=float, default=50.0, help='publish rate (default 50)')
    ap.add_argument('--signal', default='SIGKILL', choices=['SIGKILL', 'SIGINT'])
    ap.add_argument('--gap-s', type=float, default=0.0,
                    help='wait after each kill before the next subscriber starts (default 0)')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--role', choices=['publisher', 'subscriber'], help=argparse.SUPPRESS)
    ap.add_argument('--duration-s', type=float, default=0.0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role == 'publisher':
        run_publisher(args.topics, args.rate_hz, args.duration_s)
        return 0
    if args.role == 'subscriber':
        run_subscriber(args.topics)
        return 0
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', '95')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    me = [sys.executable, os.path.abspath(__file__), '--topics', str(args.topics)]
    pub = subprocess.Popen(me + ['--role', 'publisher', '--rate-hz', str(args.rate_hz),
                                 '--duration-s',
                                 str(10.0 + (5.0 + args.gap_s) * args.kills)],
                           env=env, stdout=subprocess.PIPE, text=True)
    rng = random.Random(args.seed)
    started = time.monotonic()
    events = []                     # (CLOCK_MONOTONIC time, 'start' | 'kill')
    for _ in range(args.kills):
        events.append((time.monotonic(), 'start'))
        sub = subprocess.Popen(me + ['--role', 'subscriber'], env=env,
                               stdout=subprocess.PIPE, text=True)
        if sub.stdout.readline().strip() != 'receiving':
            sub.kill()
            sub.wait()
            print('a subscriber received nothing: stopping', file=sys.stderr)
            break
        time.sleep(rng.uniform(0.0, 0.6))
        events.append((time.monotonic(), 'kill'))
        sub.send_signal(getattr(signal, args.signal))
        sub.wait()
        time.sleep(args.gap_s)
    time.sleep(3.0)                 # stalls right after the last kill
    pub.terminate()                 # its stall lines are flushed as they happen
    out, _ = pub.communicate(timeout=30.0)
    stalls = [json.loads(line) for line in out.splitlines()
              if line.startswith('{') and 'stall_s' in line]
    # each stall with the time since the last subscriber was killed and since the last
    # one was started (a subscriber is started right after the previous one was killed)
    timed = []
    for stall in stalls:
        kills = [t for t, kind in events if kind == 'kill' and t <= stall['t']]
        starts = [t for t, kind in events if kind == 'start' and t <= stall['t']]
        timed.append({'stall_s': stall['stall_s'],
                      'since_kill_s': round(stall['t'] - kills[-1], 3) if kills else None,
                      'since_start_s': round(stall['t'] - starts[-1], 3) if starts else None})
    print(json.dumps({'kills': sum(kind == 'kill' for _, kind in events),
                      'signal': args.signal, 'topics': args.topics,
                      'rate_hz': args.rate_hz, 'stalls': len(stalls),
                      'each': timed,
                      'max_stall_s': max((s['stall_s'] for s in stalls), default=0.0),
                      'transports': env.get('FASTDDS_BUILTIN_TRANSPORTS', 'default'),
                      'wall_s': round(time.monotonic() - started, 1)}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
