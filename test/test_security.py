"""Security facts and rules (docs/reliability.md, "Security").

* No input is ever executed: the package and scripts contain no ``yaml.load`` /
  ``unsafe_load`` / custom YAML loaders, ``eval``, ``exec``, ``pickle``/``marshal`` loads,
  ``os.system`` or ``shell=True``; YAML is read with ``yaml.safe_load`` only, so a
  ``!!python`` tag is a configuration error, not code.
* Tests and the Makefile isolate DDS traffic: localhost-only discovery and a distinct
  ROS_DOMAIN_ID.
* DDS security (SROS2) is unavailable in the PyPI Fast DDS build: with
  ROS_SECURITY_ENABLE=true and an enclave in the keystore, creating a node fails with
  "This Fast DDS version doesn't have the security libraries" (checked here so that a
  build that gains them is noticed and the documentation updated).
"""

import io
import os
from pathlib import Path
import re
import subprocess
import sys
import tokenize

import pytest

from uavbc_ros.core.config import ConfigError, load_config

REPO = Path(__file__).resolve().parents[1]
SOURCES = sorted(list((REPO / 'uavbc_ros').rglob('*.py')) + list((REPO / 'scripts').glob('*.py'))
                 + [REPO / 'setup.py'])
FORBIDDEN = {
    r'\byaml\.load\s*\(': 'yaml.load (use yaml.safe_load)',
    r'\byaml\.(unsafe_load|full_load|load_all|unsafe_load_all)\b': 'unsafe YAML loader',
    r'\bLoader\s*=': 'custom YAML Loader',
    r'(?<![\w.])eval\s*\(': 'eval(',
    r'(?<![\w.])exec\s*\(': 'exec(',
    r'\bpickle\.loads?\s*\(': 'pickle load',
    r'\bmarshal\.loads?\s*\(': 'marshal load',
    r'\bos\.(system|popen)\s*\(': 'os.system / os.popen',
    r'\bshell\s*=\s*True\b': 'subprocess with shell=True',
    r'(?<![\w.])__import__\s*\(': '__import__(',
}


def code_without_comments_and_strings(path: Path) -> str:
    """Source text with comments and string literals blanked (docstrings mention names)."""
    out = []
    tokens = tokenize.generate_tokens(io.StringIO(path.read_text()).readline)
    for tok in tokens:
        if tok.type in (tokenize.COMMENT, tokenize.STRING):
            continue
        out.append(tok.string)
    return ' '.join(out)


def test_sources_found():
    assert len(SOURCES) > 40
    assert REPO / 'uavbc_ros' / 'core' / 'config.py' in SOURCES


@pytest.mark.parametrize('path', SOURCES, ids=[str(p.relative_to(REPO)) for p in SOURCES])
def test_no_input_is_ever_executed(path):
    code = code_without_comments_and_strings(path)
    found = [what for pattern, what in FORBIDDEN.items() if re.search(pattern, code)]
    assert not found, '{}: {}'.format(path.relative_to(REPO), ', '.join(found))


def test_yaml_is_read_with_safe_load_only():
    text = (REPO / 'uavbc_ros' / 'core' / 'config.py').read_text()
    assert text.count('yaml.safe_load(') >= 2
    every_yaml_call = re.findall(r'yaml\.(\w+)\(', '\n'.join(
        code_without_comments_and_strings(p) for p in SOURCES).replace(' ', ''))
    assert set(every_yaml_call) <= {'safe_load', 'safe_dump', 'dump'}, set(every_yaml_call)


@pytest.mark.parametrize('payload', [
    '!!python/object/apply:os.system ["touch {marker}"]',
    '!!python/object/new:subprocess.Popen [["touch", "{marker}"]]',
    '!!python/name:os.system',
])
def test_python_tags_in_config_are_rejected_not_run(tmp_path, payload):
    marker = tmp_path / 'ran'
    path = tmp_path / 'evil.yaml'
    path.write_text('scenario:\n  altitude_m: ' + payload.format(marker=marker) + '\n')
    with pytest.raises(ConfigError, match='evil.yaml'):
        load_config(path)
    assert not marker.exists()


def test_tests_use_localhost_discovery_and_their_own_domain():
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert os.environ['ROS_DOMAIN_ID'] == os.environ.get('UAVBC_TEST_DOMAIN_ID', '77')
    assert os.environ['ROS_DOMAIN_ID'] != '0'   # not the ROS 2 default domain
    conftest = (REPO / 'test' / 'conftest.py').read_text()
    assert "os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'" in conftest
    makefile = (REPO / 'Makefile').read_text()
    assert re.search(r'^export ROS_AUTOMATIC_DISCOVERY_RANGE \?= LOCALHOST$', makefile, re.M)
    domain = re.search(r'^export ROS_DOMAIN_ID \?= (\d+)$', makefile, re.M)
    assert domain and domain.group(1) != '0'


SECURE_NODE = """
import rclpy
rclpy.init(args=['--ros-args', '--enclave', '/uavbc'])
try:
    rclpy.create_node('secure_probe')
    print('NODE CREATED')
except Exception as err:
    print('FAILED:', err)
"""


@pytest.mark.ros
def test_dds_security_is_unavailable_in_this_fast_dds_build(tmp_path):
    enclave = tmp_path / 'keystore' / 'enclaves' / 'uavbc'
    enclave.mkdir(parents=True)
    for name in ('identity_ca.cert.pem', 'cert.pem', 'key.pem', 'permissions_ca.cert.pem',
                 'governance.p7s', 'permissions.p7s'):
        (enclave / name).write_text('placeholder\n')
    env = dict(os.environ, ROS_SECURITY_ENABLE='true', ROS_SECURITY_STRATEGY='Enforce',
               ROS_SECURITY_KEYSTORE=str(tmp_path / 'keystore'))
    done = subprocess.run([sys.executable, '-c', SECURE_NODE], capture_output=True, text=True,
                          timeout=60, env=env)
    assert "This Fast DDS version doesn't have the security libraries" in done.stdout, \
        done.stdout + done.stderr
    assert 'NODE CREATED' not in done.stdout
    # without an enclave in the keystore, Enforce refuses to start at all
    env['ROS_SECURITY_KEYSTORE'] = str(tmp_path / 'empty')
    done = subprocess.run([sys.executable, '-c', SECURE_NODE], capture_output=True, text=True,
                          timeout=60, env=env)
    assert done.returncode != 0 and 'SECURITY ERROR' in done.stdout + done.stderr
