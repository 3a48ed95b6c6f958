"""Tests of the configuration schema, files and ``--set`` parsing (uavbc_ros/core/config.py).

Bad inputs live in ``test/fixtures/bad_config/*.yaml``; each fixture states in its
``# expect:`` comment lines the text the :class:`ConfigError` message must contain (the key
and the allowed range).  Every rejection must be a ConfigError with a one-line message.
"""

import array
import copy
import dataclasses
import math
import os
from pathlib import Path
import pickle
import re

import pytest
from uavbc_ros.core import config
from uavbc_ros.core.config import (coerce_value, Config, ConfigError, default_values,
                                   default_yaml_text, Field, load_config, MAX_CONFIG_BYTES,
                                   MAX_YAML_VALUES, parse_set_options, read_config_file,
                                   SCHEMA, section_class, SECTION_CLASSES, SECTIONS,
                                   short_repr, SolverOptions)
import yaml

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_YAML = REPO_ROOT / 'config' / 'default.yaml'
BAD_CONFIG_DIR = Path(__file__).resolve().parent / 'fixtures' / 'bad_config'
BAD_CONFIGS = sorted(BAD_CONFIG_DIR.glob('*.yaml'))
NUMERIC_KEYS = sorted(k for k, f in SCHEMA.items() if f.kind in ('float', 'int'))
CHOICE_KEYS = sorted(k for k, f in SCHEMA.items() if f.choices)


def _expected_fragments(path: Path) -> list:
    return [line[len('# expect: '):] for line in path.read_text().splitlines()
            if line.startswith('# expect: ')]


def _write(tmp_path: Path, text: str, name: str = 'cfg.yaml') -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _assert_one_line_error(err: pytest.ExceptionInfo, *fragments: str) -> str:
    message = str(err.value)
    assert err.type is ConfigError
    assert '\n' not in message, message
    for fragment in fragments:
        assert fragment in message, '{!r} not in {!r}'.format(fragment, message)
    return message


# --- config/default.yaml against the schema -------------------------------------------------

def test_default_yaml_has_exactly_the_schema_keys_and_defaults():
    """config/default.yaml lists every SCHEMA key once, with the schema default."""
    data = yaml.safe_load(DEFAULT_YAML.read_text())
    assert list(data) == list(SECTIONS)
    flat = {'{}.{}'.format(s, k): v for s, body in data.items() for k, v in body.items()}
    assert sorted(flat) == sorted(SCHEMA)
    for key, value in flat.items():
        field = SCHEMA[key]
        assert value == field.default, key
        if field.kind == 'float':
            assert isinstance(value, float), '{} should be written as a float'.format(key)
    assert load_config(DEFAULT_YAML) == Config.from_flat()


def test_default_yaml_documents_every_key():
    """Each key line carries the schema description (and unit) as its comment."""
    section = None
    seen = set()
    for line in DEFAULT_YAML.read_text().splitlines():
        header = re.match(r'^(\w+):\s*(#.*)?$', line)
        if header:
            section = header.group(1)
            continue
        entry = re.match(r'^  (\w+): .*?  # (.*)$', line)
        if entry:
            key = '{}.{}'.format(section, entry.group(1))
            field = SCHEMA[key]
            expected = field.description + (' [{}]'.format(field.unit) if field.unit else '')
            assert entry.group(2) == expected, key
            seen.add(key)
    assert seen == set(SCHEMA)


def test_default_yaml_text_round_trips():
    """default_yaml_text() parses back to the defaults."""
    data = yaml.safe_load(default_yaml_text())
    assert Config.from_flat({'{}.{}'.format(s, k): v for s, body in data.items()
                             for k, v in body.items()}) == Config.from_flat()


@pytest.mark.parametrize('key', sorted(SCHEMA))
def test_every_default_is_valid_for_its_own_field(key):
    """A schema default passes its own validation unchanged."""
    field = SCHEMA[key]
    assert coerce_value(key, field.default) == field.default
    assert field.description
    assert field.kind in ('float', 'int', 'bool', 'str', 'xy', 'xy_list', 'float_list')
    if field.choices:
        assert field.default in field.choices


# --- partial files and precedence ----------------------------------------------------------

def test_partial_file_merges_with_defaults(tmp_path):
    """Keys given in a file override; every other key keeps its default."""
    path = _write(tmp_path, 'scenario:\n  altitude_m: 8\n  max_speed_mps: 10.0\n'
                            'cache:\n  sigma: 0.4\n')
    cfg = load_config(path)
    assert cfg.scenario.altitude_m == 8.0 and isinstance(cfg.scenario.altitude_m, float)
    assert cfg.scenario.max_speed_mps == 10.0
    assert cfg.cache.sigma == 0.4
    changed = {'scenario.altitude_m', 'scenario.max_speed_mps', 'cache.sigma'}
    defaults = default_values()
    for key, value in cfg.flat().items():
        if key not in changed:
            assert value == defaults[key], key


def test_dotted_keys_empty_sections_and_empty_file(tmp_path):
    """Dotted top-level keys work, an all-commented section and an empty file are defaults."""
    cfg = load_config(_write(tmp_path, 'radio.source_power_w: 8.0\nharvest:\n'
                                       '  # model: nonlinear\n'))
    assert cfg.radio.source_power_w == 8.0
    assert cfg.harvest.model == 'linear'
    assert load_config(_write(tmp_path, '', 'empty.yaml')) == Config.from_flat()
    assert load_config(_write(tmp_path, '# nothing\n', 'comment.yaml')) == Config.from_flat()
    assert load_config(None) == Config.from_flat()


def test_precedence_file_then_set_then_overrides(tmp_path):
    """Defaults < file < --set < overrides."""
    path = _write(tmp_path, 'scenario:\n  altitude_m: 8.0\n  slot_s: 0.25\n'
                            'cache:\n  sigma: 0.2\n')
    cfg = load_config(path, sets=['scenario.altitude_m=9', 'cache.sigma=0.3'],
                      overrides={'cache.sigma': 0.35})
    assert cfg.scenario.altitude_m == 9.0
    assert cfg.scenario.slot_s == 0.25
    assert cfg.cache.sigma == 0.35
    assert cfg.num_slots == 400


def test_whole_number_of_slots_accepted_despite_rounding():
    """T / delta_t that is whole up to float rounding (0.9 / 0.3) is accepted."""
    cfg = Config.from_flat({'scenario.duration_s': 0.9, 'scenario.slot_s': 0.3})
    assert cfg.num_slots == 3
    assert Config.from_flat({'scenario.duration_s': 6.0, 'scenario.slot_s': 0.2}).num_slots \
        == 30


# --- --set parsing -------------------------------------------------------------------------

def test_parse_set_options_yaml_values():
    """Values are YAML scalars or lists; the key is stripped; '=' may occur in values."""
    parsed = parse_set_options([' scenario.altitude_m =8', 'scenario.start_xy_m=[1, 2.5]',
                                'radio.uplink_noise_normalised=false',
                                'harvest.model=nonlinear', 'solver.max_iterations=7',
                                'harvest.model=a=b'])
    assert parsed == {'scenario.altitude_m': 8, 'scenario.start_xy_m': [1, 2.5],
                      'radio.uplink_noise_normalised': False,
                      'harvest.model': 'a=b', 'solver.max_iterations': 7}
    assert parse_set_options(None) == {}
    assert parse_set_options([]) == {}


def test_set_options_applied_and_typed():
    """--set values are converted to the schema types."""
    cfg = load_config(sets=['scenario.altitude_m=8', 'scenario.start_xy_m=[1, 2.5]',
                            'radio.uplink_noise_normalised=false', 'harvest.model=nonlinear',
                            'solver.max_iterations=7', 'scenario.duration_s=1e2'])
    assert cfg.scenario.altitude_m == 8.0 and isinstance(cfg.scenario.altitude_m, float)
    assert cfg.scenario.start_xy_m == [1.0, 2.5]
    assert cfg.radio.uplink_noise_normalised is False
    assert cfg.harvest.model == 'nonlinear'
    assert cfg.solver.max_iterations == 7 and isinstance(cfg.solver.max_iterations, int)
    assert cfg.scenario.duration_s == 100.0


@pytest.mark.parametrize('item, fragments', [
    ('scenario.altitude_m', ['--set expects KEY=VALUE', "'scenario.altitude_m'"]),
    ('altitude_m=5', ["unknown configuration key 'altitude_m'", 'known sections: scenario']),
    ('scenario.height_m=5', ["'scenario.height_m'", 'keys of section scenario']),
    ('scenario.altitude_m=', ['scenario.altitude_m must be a finite number > 0']),
    ('scenario.altitude_m=nan', ['scenario.altitude_m must be a finite number > 0']),
    ('scenario.altitude_m=inf', ['scenario.altitude_m must be a finite number']),
    ('scenario.altitude_m=[1, 2]', ['scenario.altitude_m must be a finite number']),
    ('scenario.altitude_m={a: 1}', ['scenario.altitude_m must be a finite number']),
    ('scenario.start_xy_m=1,2', ['scenario.start_xy_m must be a list [x, y]']),
    ('scenario.start_xy_m=[1, ]', ['scenario.start_xy_m must be a list [x, y]']),
    ('backscatter.eta_max=1', ['backscatter.eta_max must be a finite number > 0 and < 1']),
    ('cache.sigma=2', ['cache.sigma must be a finite number >= 0 and <= 1']),
    ('harvest.model=sigmoid', ['harvest.model must be one of linear, nonlinear']),
    ('solver.max_iterations=ten', ['solver.max_iterations must be an integer']),
    ('radio.uplink_noise_normalised=maybe', ['radio.uplink_noise_normalised must be true '
                                             'or false']),
    ('scenario.duration_s=10.25', ['scenario.duration_s must be a whole number']),
])
def test_bad_set_options_rejected(item, fragments):
    """Each bad --set is a one-line ConfigError naming the key and the allowed range."""
    with pytest.raises(ConfigError) as err:
        load_config(sets=[item])
    _assert_one_line_error(err, *fragments)


# --- bad files -----------------------------------------------------------------------------

def test_bad_config_fixtures_present():
    """The fixture folder is not empty and every fixture states what it expects."""
    assert len(BAD_CONFIGS) >= 40
    for path in BAD_CONFIGS:
        assert _expected_fragments(path), path.name


@pytest.mark.parametrize('path', BAD_CONFIGS, ids=[p.stem for p in BAD_CONFIGS])
def test_bad_config_file_rejected(path):
    """Each fixture is rejected with a one-line ConfigError containing its expectations."""
    with pytest.raises(ConfigError) as err:
        load_config(path)
    _assert_one_line_error(err, *_expected_fragments(path))


def test_missing_file_rejected(tmp_path):
    """A missing file is a ConfigError that names the path."""
    missing = tmp_path / 'nope' / 'missing.yaml'
    with pytest.raises(ConfigError) as err:
        load_config(missing)
    _assert_one_line_error(err, str(missing), 'does not exist')


def test_directory_and_binary_file_rejected(tmp_path):
    """A directory or a non-UTF-8 file is a ConfigError that names the path."""
    with pytest.raises(ConfigError) as err:
        read_config_file(tmp_path)
    _assert_one_line_error(err, 'cannot read config file', str(tmp_path))
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'\xff\xfe\x00garbage')
    with pytest.raises(ConfigError) as err:
        read_config_file(binary)
    _assert_one_line_error(err, str(binary))


# --- schema-wide rejection of non-numbers and out-of-range numbers -------------------------

@pytest.mark.parametrize('key', NUMERIC_KEYS)
@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf, 'abc', True, None, [1.0],
                                   {'a': 1}, 10 ** 400])
def test_numeric_keys_reject_non_numbers(key, value):
    """NaN, inf, strings, bools, None, containers and huge ints are rejected."""
    with pytest.raises(ConfigError) as err:
        coerce_value(key, value)
    _assert_one_line_error(err, key + ' must be ' + SCHEMA[key].range_text())


def _outside(field: Field):
    """Values just outside and exactly on each bound, with whether they are allowed."""
    cases = []
    for bound, is_open, sign in ((field.low, field.low_open, -1.0),
                                 (field.high, field.high_open, 1.0)):
        if bound is None:
            continue
        if field.kind == 'int':
            cases.append((int(bound) + int(sign), False))
            cases.append((int(bound), not is_open))
        else:
            cases.append((bound + sign * max(abs(bound), 1.0) * 1e-6, False))
            cases.append((float(bound), not is_open))
    return cases


@pytest.mark.parametrize('key', NUMERIC_KEYS)
def test_numeric_bounds_open_and_closed(key):
    """Closed bounds accept the bound itself; open bounds and beyond are rejected."""
    field = SCHEMA[key]
    cases = _outside(field)
    assert cases, '{} has no range; every number in the schema needs one'.format(key)
    for value, allowed in cases:
        if allowed:
            assert coerce_value(key, value) == value
        else:
            with pytest.raises(ConfigError) as err:
                coerce_value(key, value)
            _assert_one_line_error(err, key, field.range_text(), repr(value))


@pytest.mark.parametrize('key', CHOICE_KEYS)
def test_choice_keys_reject_unknown_names(key):
    """String options accept only their listed names (case-sensitive)."""
    field = SCHEMA[key]
    for choice in field.choices:
        assert coerce_value(key, choice) == choice
    for bad in ('not-a-choice', field.default.upper() + '_', '', 3, None):
        with pytest.raises(ConfigError) as err:
            coerce_value(key, bad)
        _assert_one_line_error(err, key, 'one of ' + ', '.join(field.choices))


def test_range_text_examples():
    """The range wording used in messages and docs."""
    assert SCHEMA['backscatter.eta_max'].range_text() == 'a finite number > 0 and < 1'
    assert SCHEMA['cache.sigma'].range_text() == 'a finite number >= 0 and <= 1'
    assert SCHEMA['harvest.model'].range_text() == 'one of linear, nonlinear'
    assert SCHEMA['radio.uplink_noise_normalised'].range_text() == 'true or false'
    assert SCHEMA['scenario.start_xy_m'].range_text() == \
        'a list [x, y] of two finite numbers, each >= -1e+06 and <= 1e+06'


def test_paper_ranges_of_key_parameters():
    """Physical limits: positive lengths, times, powers, speeds; eta_max in (0, 1)."""
    for key in ('scenario.altitude_m', 'scenario.duration_s', 'scenario.slot_s',
                'scenario.max_speed_mps', 'radio.source_power_w', 'radio.bandwidth_hz',
                'harvest.max_power_w', 'buffer.capacity_j', 'solver.time_limit_s'):
        field = SCHEMA[key]
        assert field.low == 0.0 and field.low_open, key
    eta = SCHEMA['backscatter.eta_max']
    assert (eta.low, eta.high, eta.low_open, eta.high_open) == (0.0, 1.0, True, True)
    sigma = SCHEMA['cache.sigma']
    assert (sigma.low, sigma.high, sigma.low_open, sigma.high_open) == (0.0, 1.0, False, False)


# --- the Config object ---------------------------------------------------------------------

def test_config_is_immutable_and_updated_returns_a_copy():
    """Config cannot be changed in place; updated() and replace() validate and copy."""
    cfg = Config.from_flat()
    with pytest.raises(AttributeError):
        cfg.scenario = None
    section = cfg.scenario     # a frozen section dataclass holding copies
    with pytest.raises(dataclasses.FrozenInstanceError):
        section.altitude_m = 1.0
    section.start_xy_m[0] = 99.0
    assert cfg.scenario.start_xy_m == [0.0, 10.0] and cfg.scenario.altitude_m == 10.0
    new = cfg.updated({'scenario.altitude_m': 8})
    assert new.scenario.altitude_m == 8.0 and cfg.scenario.altitude_m == 10.0
    assert cfg.replace(scenario__altitude_m=8) == new
    with pytest.raises(ConfigError):
        cfg.updated({'scenario.altitude_m': -1})
    with pytest.raises(ConfigError):
        cfg.updated({'scenario.duration_s': 10.3})
    flat = cfg.flat()
    flat['scenario.start_xy_m'][0] = 99.0
    assert cfg.scenario.start_xy_m == [0.0, 10.0]


def test_config_access_views():
    """Attribute, get(), flat() and nested() views agree."""
    cfg = Config.from_flat({'cache.sigma': 0.25})
    assert cfg.cache.sigma == cfg.get('cache.sigma') == cfg.flat()['cache.sigma'] == \
        cfg.nested()['cache']['sigma'] == 0.25
    assert list(cfg.nested()) == list(SECTIONS)
    assert Config.from_flat({'{}.{}'.format(s, k): v for s, body in cfg.nested().items()
                             for k, v in body.items()}) == cfg
    with pytest.raises(ConfigError):
        cfg.get('cache.nope')
    with pytest.raises(AttributeError):
        cfg.nope
    with pytest.raises(AttributeError):
        cfg.cache.nope
    assert cfg.num_slots == 200


def test_config_equality_hash_pickle_copy():
    """Equal configs hash equal; pickle and (deep)copy round-trip Config and its sections."""
    cfg = Config.from_flat({'harvest.model': 'nonlinear'})
    assert cfg == Config.from_flat({'harvest.model': 'nonlinear'})
    assert hash(cfg) == hash(Config.from_flat({'harvest.model': 'nonlinear'}))
    assert cfg != Config.from_flat()
    assert len({cfg, Config.from_flat({'harvest.model': 'nonlinear'})}) == 1
    for clone in (pickle.loads(pickle.dumps(cfg)), copy.copy(cfg), copy.deepcopy(cfg)):
        assert clone == cfg and clone.harvest.model == 'nonlinear'
    section = pickle.loads(pickle.dumps(cfg.scenario))
    assert section.altitude_m == 10.0
    assert copy.deepcopy(cfg.scenario).slot_s == 0.5


def test_from_flat_rejects_unknown_keys():
    """Unknown dotted keys are rejected, naming the section's keys when it exists."""
    with pytest.raises(ConfigError) as err:
        Config.from_flat({'cache.demand': 1.0})
    _assert_one_line_error(err, "'cache.demand'", 'keys of section cache: sigma, demand_bits')
    with pytest.raises(ConfigError) as err:
        Config.from_flat({'caches.sigma': 1.0})
    _assert_one_line_error(err, "'caches.sigma'", 'known sections: ' + ', '.join(SECTIONS))


# --- hostile files and values: bounded size, bounded messages ------------------------------

def _shared_nesting(depth: int) -> list:
    """[x] * 9 nested ``depth`` times over one shared list: 9^depth leaves in a few KB."""
    value = [1.0] * 9
    for _ in range(depth):
        value = [value] * 9
    return value


@pytest.mark.parametrize('key', ['scenario.start_xy_m', 'scenario.altitude_m',
                                 'solver.max_iterations', 'harvest.model',
                                 'radio.uplink_noise_normalised'])
def test_error_message_of_a_huge_value_is_short(key):
    """Coerce_value prints a bounded repr: 9^6 shared leaves (a 25 MB repr) give < 300 chars.

    Before the bound the message held the whole repr (an alias bomb of a YAML file is such
    a value, with far more leaves, and hung ``uavbc plan``).
    """
    with pytest.raises(ConfigError) as err:
        coerce_value(key, _shared_nesting(6))
    message = _assert_one_line_error(err, key + ' must be')
    assert len(message) < 300, len(message)
    with pytest.raises(ConfigError) as err:
        coerce_value(key, 'x' * 10 ** 6)
    assert len(str(err.value)) < 300
    with pytest.raises(ConfigError) as err:
        coerce_value('scenario.' + 'y' * 10 ** 5, 1.0)
    assert len(str(err.value)) < 400


def test_short_repr_bounds_any_value():
    """Short_repr never fails and never grows with the value."""
    loop: list = [1.0]
    loop.append(loop)
    for value in (_shared_nesting(8), loop, 'x' * 10 ** 5, 10 ** 4000, {i: i for i in range(99)},
                  array.array('d', range(1000))):
        assert len(short_repr(value)) < 200
    assert short_repr([0.0, 10.0, 5.0]) == '[0.0, 10.0, 5.0]'
    assert short_repr('ten') == "'ten'"


def test_alias_bomb_set_option_is_refused_quickly():
    """A --set value with nested aliases is refused with a short line, not printed whole."""
    bomb = '[&a [1,1,1,1,1,1,1,1,1], &b [*a,*a,*a,*a,*a,*a,*a,*a,*a], ' + ', '.join(
        '&{} [{}]'.format(c, ','.join(['*' + p] * 9)) for p, c in zip('bcdefg', 'cdefgh')) + \
        ', [' + ','.join(['*h'] * 9) + ']]'
    with pytest.raises(ConfigError) as err:
        load_config(sets=['scenario.start_xy_m=' + bomb])
    message = _assert_one_line_error(err, 'scenario.start_xy_m must be a list [x, y]')
    assert len(message) < 300


@pytest.mark.slow
def test_recursive_and_deep_yaml_rejected(tmp_path):
    """A value that contains itself and 5000 nested lists are one-line errors."""
    path = _write(tmp_path, 'scenario:\n  start_xy_m: ' + '[' * 5000 + ']' * 5000 + '\n')
    with pytest.raises(ConfigError) as err:
        read_config_file(path)
    _assert_one_line_error(err, str(path))


@pytest.mark.slow
def test_yaml_value_limit_counts_aliases(tmp_path):
    """Up to MAX_YAML_VALUES values with aliases expanded are read; one more is refused."""
    # one mapping + one key + one list of n items: n + 3 values
    n = MAX_YAML_VALUES - 3
    ok = _write(tmp_path, 'cache:\n  sigma: &s 0.5\nscenario:\n  start_xy_m: [*s, *s]\n')
    assert read_config_file(ok)['scenario.start_xy_m'] == [0.5, 0.5]
    exact = _write(tmp_path, 'scenario: [' + ', '.join(['0'] * (n - 2)) + ']\n', 'exact.yaml')
    with pytest.raises(ConfigError) as err:        # within the limit: the mapping error
        read_config_file(exact)
    _assert_one_line_error(err, "section 'scenario' must be a mapping")
    over = _write(tmp_path, 'scenario: &x [' + ', '.join(['0'] * (n - 2)) + ']\nz: *x\n',
                  'over.yaml')
    with pytest.raises(ConfigError) as err:
        read_config_file(over)
    _assert_one_line_error(err, 'more than {} values'.format(MAX_YAML_VALUES))


def test_duplicate_keys_and_sections_rejected_with_their_lines(tmp_path):
    """A repeated key or section names the dotted key and both lines; merge keys still work."""
    path = _write(tmp_path, 'scenario:\n  slot_s: 0.5\n  slot_s: 0.25\n')
    with pytest.raises(ConfigError) as err:
        read_config_file(path)
    _assert_one_line_error(err, str(path), "key 'scenario.slot_s' is given twice (lines 2 and 3)")
    path = _write(tmp_path, 'cache: {sigma: 0.1}\ncache: {demand_bits: 1.0}\n')
    with pytest.raises(ConfigError) as err:
        read_config_file(path)
    _assert_one_line_error(err, "section 'cache' is given twice (lines 1 and 2)")
    path = _write(tmp_path, 'scenario:\n  altitude_m: 5.0\n  "altitude_m": 6.0\n')
    with pytest.raises(ConfigError) as err:
        read_config_file(path)
    _assert_one_line_error(err, "'scenario.altitude_m' is given twice")
    merged = _write(tmp_path, 'cache: &c {sigma: 0.1}\nbuffer: {capacity_j: 2.0}\n'
                    'x.y: {<<: *c, sigma: 0.2}\n')
    assert read_config_file(merged)['x.y'] == {'sigma': 0.2}


@pytest.mark.parametrize('device', ['/dev/zero', '/dev/urandom', '/dev/null'])
def test_device_files_rejected_before_reading(device):
    """Character devices are refused from their file type (no byte is read)."""
    if not os.path.exists(device):
        pytest.skip('{} does not exist on this system'.format(device))
    with pytest.raises(ConfigError) as err:
        read_config_file(device)
    _assert_one_line_error(err, 'cannot read config file ' + device, 'not a regular file',
                           str(MAX_CONFIG_BYTES))


def test_fifo_rejected_without_blocking(tmp_path):
    """A named pipe with no writer is refused at once (opening it does not block)."""
    fifo = tmp_path / 'cfg.yaml'
    os.mkfifo(fifo)
    with pytest.raises(ConfigError) as err:
        read_config_file(fifo)
    _assert_one_line_error(err, str(fifo), 'not a regular file')


def test_config_file_size_limit(tmp_path):
    """A file of MAX_CONFIG_BYTES is read; one byte more is refused, naming both sizes."""
    body = 'scenario:\n  altitude_m: 12.0\n'
    exact = _write(tmp_path, body + '#' * (MAX_CONFIG_BYTES - len(body) - 1) + '\n')
    assert exact.stat().st_size == MAX_CONFIG_BYTES
    assert read_config_file(exact) == {'scenario.altitude_m': 12.0}
    big = _write(tmp_path, body + '#' * (MAX_CONFIG_BYTES - len(body)) + '\n', 'big.yaml')
    with pytest.raises(ConfigError) as err:
        read_config_file(big)
    _assert_one_line_error(err, str(big), '{} bytes'.format(MAX_CONFIG_BYTES + 1),
                           'at most {}'.format(MAX_CONFIG_BYTES))


@pytest.mark.parametrize('key', sorted(k for k, f in SCHEMA.items() if f.kind == 'xy'))
def test_xy_keys_have_a_range(key):
    """Coordinates within +-1e6 m; 1e155 (which overflowed the model to a traceback) fails."""
    assert coerce_value(key, [-1.0e6, 1.0e6]) == [-1.0e6, 1.0e6]
    for bad in ([1e155, 0.0], [0.0, -1.0e6 - 1.0], '[1e155, 0]', [10 ** 400, 0]):
        with pytest.raises(ConfigError) as err:
            coerce_value(key, bad)
        _assert_one_line_error(err, key + ' must be a list [x, y] of two finite numbers, each '
                               '>= -1e+06 and <= 1e+06')


def test_xy_keys_accept_array_array():
    """Double arrays from rclpy come as array.array('d'): accepted like a list."""
    assert coerce_value('scenario.end_xy_m', array.array('d', [20.0, 12.0])) == [20.0, 12.0]
    assert Config.from_flat({'scenario.start_xy_m': array.array('q', [1, 2])}).get(
        'scenario.start_xy_m') == [1.0, 2.0]
    with pytest.raises(ConfigError) as err:
        coerce_value('scenario.end_xy_m', array.array('d', [1.0, 2.0, 3.0]))
    _assert_one_line_error(err, "got array('d', [1.0, 2.0, 3.0])")


@pytest.mark.parametrize('value', [object(), b'\x00' * 10, {1, 2}, complex(1, 2),
                                   array.array('d', [1.0]), [[1.0], [2.0]], range(2)])
def test_wrong_types_are_one_line(value):
    """Any Python type for any key kind gives one ConfigError line, never another exception."""
    for key in ('scenario.altitude_m', 'solver.max_iterations', 'scenario.start_xy_m',
                'harvest.model', 'radio.uplink_noise_normalised'):
        with pytest.raises(ConfigError) as err:
            coerce_value(key, value)
        _assert_one_line_error(err, key + ' must be')


@pytest.mark.ros
def test_ros_param_set_of_a_double_array_is_accepted():
    """``ros2 param set /planner scenario.end_xy_m [20.0,12.0]``: the value rclpy builds.

    The parameter service hands the node ``array.array('d', ...)``; it was refused with
    "must be a list [x, y] of two finite numbers, got array('d', [20.0, 12.0])".
    """
    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
    from rclpy.parameter import Parameter

    from uavbc_ros.nodes.ros_params import config_with_parameters
    msg = ParameterMsg(name='scenario.end_xy_m', value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[20.0, 12.0]))
    param = Parameter.from_parameter_msg(msg)
    assert isinstance(param.value, array.array)
    cfg = config_with_parameters(Config.from_flat(), [param])
    assert cfg.get('scenario.end_xy_m') == [20.0, 12.0]


# --- section dataclasses generated from the schema ------------------------------------------
def test_every_schema_key_is_a_field_of_its_section_class():
    """Each section class has one field per key, with the schema default and the dotted key."""
    for section, cls in SECTION_CLASSES.items():
        assert cls.section == section and getattr(config, cls.__name__) is cls
        fields = {f.name: f for f in dataclasses.fields(cls)}
        own = [k for k in SCHEMA if k.startswith(section + '.')]
        assert list(fields)[:len(own)] == [k.split('.', 1)[1] for k in own]
        default = cls()
        for name, field in fields.items():
            key = field.metadata['key']
            assert getattr(default, name) == SCHEMA[key].default
        with pytest.raises(dataclasses.FrozenInstanceError):
            default.__setattr__(own[0].split('.', 1)[1], None)


def test_config_sections_are_the_section_dataclasses():
    """cfg.<section> is an instance of its class holding the configured values."""
    cfg = load_config(overrides={'scenario.altitude_m': 7, 'harvest.model': 'nonlinear',
                                 'scenario.start_xy_m': [1, 2]})
    assert isinstance(cfg.scenario, SECTION_CLASSES['scenario'])
    assert cfg.scenario == SECTION_CLASSES['scenario'].from_config(cfg)
    assert (cfg.scenario.altitude_m, cfg.harvest.model) == (7.0, 'nonlinear')
    assert cfg.scenario.start_xy_m == [1.0, 2.0]
    assert pickle.loads(pickle.dumps(cfg.harvest)) == cfg.harvest
    with pytest.raises(AttributeError, match=r'^scenario\.altitude is not a configuration key$'):
        cfg.scenario.altitude
    with pytest.raises(AttributeError):
        cfg.nosuchsection


def test_solver_options_is_the_solver_section():
    """The generated solver section is SolverOptions (plus benchmark.fixed_path)."""
    assert SolverOptions is SECTION_CLASSES['solver']
    keys = SolverOptions.keys()
    assert list(keys.values()) == [k for k in SCHEMA if k.startswith('solver.')] + [
        'benchmark.fixed_path']
    assert SolverOptions() == load_config().solver
    assert SolverOptions(method='bcd', patience=4).method == 'bcd'
    with pytest.raises(TypeError):
        SolverOptions(1e-3)     # keywords only: a new schema key would shift positions


def test_a_key_added_to_the_schema_appears_in_its_section_class(monkeypatch):
    """No hand copy: section_class() builds the fields from SCHEMA, new sections included."""
    monkeypatch.setitem(SCHEMA, 'harvest.toy_gain', Field('float', 2.5, 'a toy key', '',
                                                          low=0.0))
    monkeypatch.setitem(SCHEMA, 'toy_fleet.size', Field('int', 3, 'a toy section', '',
                                                        low=1))
    monkeypatch.setitem(SCHEMA, 'toy_fleet.home_xy_m', Field('xy', [1.0, 2.0], 'a list', 'm'))
    harvest = section_class('harvest')
    assert harvest().toy_gain == 2.5 and harvest.keys()['toy_gain'] == 'harvest.toy_gain'
    fleet = section_class('toy_fleet')
    assert fleet.__name__ == 'ToyFleetSection' and fleet().size == 3
    first, second = fleet(), fleet()
    first.home_xy_m[0] = 9.0          # list defaults are fresh copies
    assert second.home_xy_m == [1.0, 2.0] and SCHEMA['toy_fleet.home_xy_m'].default[0] == 1.0
    monkeypatch.setitem(SCHEMA, 'toy_fleet.class', Field('int', 1, 'a keyword', ''))
    with pytest.raises(ValueError, match='toy_fleet.class cannot be a field'):
        section_class('toy_fleet')
    with pytest.raises(ValueError, match='no key'):
        section_class('nosuchsection')


def test_a_schema_default_outside_its_range_fails_at_import(monkeypatch):
    """A schema edit whose default does not validate is refused, naming the key."""
    monkeypatch.setitem(SCHEMA, 'cache.sigma', Field('float', 2.0, 'bad', '', low=0.0,
                                                     high=1.0))
    with pytest.raises(ConfigError, match=r'cache\.sigma must be'):
        config._check_defaults()
    monkeypatch.setitem(SCHEMA, 'cache.sigma', Field('float', 1, 'an int', '', low=0.0))
    with pytest.raises(ValueError, match='schema default of cache.sigma'):
        config._check_defaults()


def test_a_section_named_as_a_config_attribute_is_refused(monkeypatch):
    """cfg.<section> must reach the section: a section called ``flat`` fails at import."""
    monkeypatch.setattr(config, 'SECTIONS', config.SECTIONS + ('flat',))
    with pytest.raises(ValueError, match='attributes of Config: flat'):
        config._check_section_names()
