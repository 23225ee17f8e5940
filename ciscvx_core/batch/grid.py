"""Grid files: a base task file and the values to vary → the goals of a batch.

::

    base: config/monopod_flat.yaml    # a task file (config/*.yaml); relative to the current
                                      # directory, else to the grid file's directory
    mode: product                     # product (cartesian, the default) | zip (element-wise)
    set:                              # optional: dotted keys set on every goal
      solver.time_limit_s: 300
    vary:                             # dotted keys into the task file, each a list of values
      goal.qpos.0: [0.3, 0.4, 0.5]
      solver.seed: [0, 1]

A dotted key names one value of the task mapping (``ciscvx_core.io.tasks``):
``goal.qpos.N`` / ``goal.qvel.N`` / ``initial.qpos.N`` / ``initial.qvel.N`` (entry ``N`` of a
list the base task has), ``terrain.type`` / ``terrain.amplitude`` / ``terrain.wavelength``,
``horizon.min`` / ``horizon.max`` and ``solver.NAME`` for any solver setting of
``ciscvx_core.config.SOLVER_SETTINGS``. A malformed grid raises :class:`GridError` with a message
that names the file and the key; the goals' values are checked later, per goal, by
``io.tasks.task_from_dict`` (a bad value is that goal's row, not the end of the batch).
"""
import copy
import hashlib
import itertools
import json
import math
import numbers
import os
from dataclasses import dataclass

import yaml

MODES = ('product', 'zip')
GRID_KEYS = ('base', 'mode', 'vary', 'set', 'name')
LIST_SECTIONS = {'initial': ('qpos', 'qvel'), 'goal': ('qpos', 'qvel')}
MAPPING_SECTIONS = {'terrain': ('type', 'amplitude', 'wavelength'), 'horizon': ('min', 'max')}
#: The most goals one grid may make (a typo in a product should not queue a million solves).
MAX_GOALS = 10000


class GridError(ValueError):
    """A grid file that cannot make goals (unreadable, unknown or malformed keys, bad lists)."""


@dataclass(frozen=True)
class GoalSpec:
    """One goal of a grid: its position ``index`` in the grid, its ``id`` (stable: made from
    ``params``, so a reordered grid keeps its results), ``params`` (``{dotted key: value}`` of
    the varied keys) and ``task`` (the task mapping, base with ``set`` and ``params``
    applied, named ``id``)."""

    index: int
    id: str
    params: dict
    task: dict


@dataclass(frozen=True)
class Grid:
    """A parsed grid file: ``keys`` are the varied dotted keys in file order, ``goals`` the
    :class:`GoalSpec` of each combination (``product``: the last key varies fastest)."""

    path: str
    base: str
    mode: str
    keys: tuple
    fixed: dict
    goals: tuple
    name: str = ''

    def describe(self):
        """The grid's metadata as written into ``index.json``'s ``grid``."""
        return dict(path=self.path, base=self.base, mode=self.mode, keys=list(self.keys),
                    fixed=dict(self.fixed), name=self.name, goals=len(self.goals))


def goal_id(params, fixed=None):
    """``g-`` and 10 hex digits of the SHA-1 of ``params`` (and the grid's ``set`` values,
    when there are any) as canonical JSON."""
    text = json.dumps([params, fixed] if fixed else params, sort_keys=True,
                      separators=(',', ':'))
    return 'g-' + hashlib.sha1(text.encode()).hexdigest()[:10]


def _scalar(value):
    return value is None or isinstance(value, (str, bool, numbers.Real)) and not (
        isinstance(value, float) and not math.isfinite(value))


def check_key(key, base, where):
    """Raise :class:`GridError` unless dotted ``key`` names a value of task mapping ``base``."""
    from ..config import SOLVER_SETTINGS, unknown_message
    if not isinstance(key, str) or not key:
        raise GridError(f'{where}: keys must be dotted strings such as goal.qpos.0, got {key!r}')
    parts = key.split('.')
    head = parts[0]
    if head in LIST_SECTIONS:
        if len(parts) != 3 or parts[1] not in LIST_SECTIONS[head]:
            raise GridError(f'{where}: {key!r}: expected {head}.qpos.N or {head}.qvel.N')
        values = (base.get(head) or {}).get(parts[1])
        if not isinstance(values, list):
            raise GridError(f'{where}: {key!r}: the base task has no list {head}.{parts[1]}')
        if not parts[2].isdigit() or int(parts[2]) >= len(values):
            raise GridError(f'{where}: {key!r}: index {parts[2]!r} is not an entry of '
                            f'{head}.{parts[1]} (0..{len(values) - 1})')
    elif head in MAPPING_SECTIONS:
        if len(parts) != 2 or parts[1] not in MAPPING_SECTIONS[head]:
            known = ', '.join(f'{head}.{k}' for k in MAPPING_SECTIONS[head])
            raise GridError(f'{where}: unknown key {key!r}; known: {known}')
    elif head == 'solver':
        if len(parts) != 2 or parts[1] not in SOLVER_SETTINGS:
            raise GridError(f'{where}: {key!r}: {unknown_message([".".join(parts[1:])])}')
    else:
        raise GridError(f'{where}: unknown key {key!r}; a key starts with one of '
                        f'{", ".join(list(LIST_SECTIONS) + list(MAPPING_SECTIONS))}, solver')


def apply(task, key, value):
    """Set dotted ``key`` (checked by :func:`check_key`) to ``value`` in task mapping ``task``
    (changed in place)."""
    parts = key.split('.')
    head = parts[0]
    if head in LIST_SECTIONS:
        task[head][parts[1]][int(parts[2])] = value
        return
    section = task.get(head)
    if not isinstance(section, dict):
        section = {'type': 'flat'} if head == 'terrain' else {}
        task[head] = section
    name = parts[1]
    if head == 'terrain' and name == 'type' and 'kind' in section:
        section.pop('kind')
    section[name] = value


def _resolve_base(base, grid_path):
    if os.path.isabs(base) or os.path.exists(base):
        return base
    beside = os.path.join(os.path.dirname(os.path.abspath(grid_path)), base)
    return beside if os.path.exists(beside) else base


def _read_yaml(path, what):
    try:
        with open(path) as f:
            return yaml.safe_load(f)
    except OSError as exc:
        raise GridError(f'cannot read {what} {path}: {exc}') from None
    except yaml.YAMLError as exc:
        raise GridError(f'{what} {path} is not valid YAML: {exc}') from None


def parse_grid(d, path='<grid>', base_task=None):
    """The :class:`Grid` of grid mapping ``d`` (read from ``path``); ``base_task``: the base
    task mapping (default: read from ``d['base']``). Raises :class:`GridError`."""
    if not isinstance(d, dict):
        raise GridError(f'{path}: a grid must be a mapping with keys {", ".join(GRID_KEYS)}')
    unknown = [k for k in d if k not in GRID_KEYS]
    if unknown:
        raise GridError(f'{path}: unknown grid key(s) {", ".join(map(repr, unknown))}; known: '
                        f'{", ".join(GRID_KEYS)}')
    base = d.get('base')
    if not isinstance(base, str) or not base:
        raise GridError(f'{path}: base must name a task file, e.g. base: '
                        f'config/monopod_reduced.yaml')
    base = _resolve_base(base, path)
    if base_task is None:
        base_task = _read_yaml(base, 'base task file')
    if not isinstance(base_task, dict):
        raise GridError(f'{path}: base task file {base} is not a task mapping')
    mode = d.get('mode', 'product')
    if mode not in MODES:
        raise GridError(f'{path}: mode must be one of {", ".join(MODES)}, got {mode!r}')
    vary, fixed = d.get('vary'), d.get('set') or {}
    if not isinstance(vary, dict) or not vary:
        raise GridError(f'{path}: vary must be a non-empty mapping of dotted keys to lists of '
                        f'values, e.g. goal.qpos.0: [0.2, 0.3]')
    if not isinstance(fixed, dict):
        raise GridError(f'{path}: set must be a mapping of dotted keys to values')
    for key, value in fixed.items():
        check_key(key, base_task, f'{path}: set')
        if not _scalar(value):
            raise GridError(f'{path}: set: {key}: expected a number, a string, a bool or '
                            f'null, got {value!r}')
    for key, values in vary.items():
        check_key(key, base_task, f'{path}: vary')
        if key in fixed:
            raise GridError(f'{path}: {key} is both in set and in vary')
        if not isinstance(values, list) or not values:
            raise GridError(f'{path}: vary: {key}: expected a non-empty list of values, '
                            f'got {values!r}')
        bad = [v for v in values if not _scalar(v)]
        if bad:
            raise GridError(f'{path}: vary: {key}: expected numbers, strings, bools or nulls, '
                            f'got {bad[0]!r}')
    keys = tuple(vary)
    if mode == 'zip':
        lengths = {k: len(v) for k, v in vary.items()}
        if len(set(lengths.values())) > 1:
            raise GridError(f'{path}: mode zip needs lists of one length, got ' +
                            ', '.join(f'{k}: {n}' for k, n in lengths.items()))
        combos = list(zip(*vary.values()))
    else:
        count = math.prod(len(v) for v in vary.values())
        if count > MAX_GOALS:
            raise GridError(f'{path}: the product makes {count} goals, at most {MAX_GOALS}')
        combos = list(itertools.product(*vary.values()))
    if len(combos) > MAX_GOALS:
        raise GridError(f'{path}: {len(combos)} goals, at most {MAX_GOALS}')
    goals, seen = [], {}
    for i, combo in enumerate(combos):
        params = dict(zip(keys, combo))
        gid = goal_id(params, fixed)
        if gid in seen:
            raise GridError(f'{path}: goals {seen[gid]} and {i} have the same values {params}')
        seen[gid] = i
        task = copy.deepcopy(base_task)
        for key, value in list(fixed.items()) + list(params.items()):
            apply(task, key, value)
        task['name'] = gid
        goals.append(GoalSpec(index=i, id=gid, params=params, task=task))
    name = d.get('name') or os.path.splitext(os.path.basename(path))[0]
    return Grid(path=path, base=base, mode=mode, keys=keys, fixed=dict(fixed),
                goals=tuple(goals), name=str(name))


def load_grid(path):
    """The :class:`Grid` of the grid file at ``path`` (YAML); raises :class:`GridError`."""
    return parse_grid(_read_yaml(path, 'grid file'), path=os.fspath(path))
