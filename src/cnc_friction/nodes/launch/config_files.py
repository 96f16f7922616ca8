"""
config/<node>.yaml: every parameter of a node at its default, described.

Read through the node's public parameter API
(``python -m cnc_friction.client.graph --write-config config``).
"""
from __future__ import annotations

import json
import math
import os

from rcl_interfaces.srv import ListParameters
import rclpy
from rclpy.context import Context

from .bring_up import _context, NODE_CLASSES
from .. import MONITOR, NODE_NAMES, PLANT, SLAVE, SUPERVISOR


_BUILT_IN_PARAMETERS = ('use_sim_time', 'start_type_description_service')
_CONFIG_HEADERS = {
    PLANT: ["The worktable plant: core WorktableParams (the dataclass's dotted names) and the",
            "node's own settings. Read-only entries are structural: settable here, at start-up."],
    SLAVE: ['The slave controller: core ControllerParams (axis gains under gains.),',
            'CompensationParams (compensation.), the nominal plant model (nominal., read-only)',
            'and the pulse functions (pulse.<channel>.amplitude.* / .duration.*; empty arrays:',
            'no function for that channel; channels x, y for both directions, x_pos / x_neg /',
            'y_pos / y_neg for one new direction of motion).'],
    SUPERVISOR: ['The learning supervisor: the test motion ~/run_test and ~/evaluate run, the',
                 'mode ~/set_compensation pushes to the slave (set_compensation.mode), the',
                 'learning settings (core LearningSettings under learning.) and the',
                 "learning's own switches, online monitoring beside J_r (core",
                 'MonitoringSettings under monitoring.), and functions_file (empty:',
                 '$CNC_FRICTION_HOME or ~/.cnc_friction, then <namespace or',
                 'default>/learned_<learning.mode>.json).'],
    MONITOR: ['The performance monitor: monitoring time and required performance J_r.'],
}


def default_parameters(node_name: str, context: Context | None = None) -> dict:
    """Parameter name -> (default value, descriptor) of a node, in declaration order."""
    context, owns = _context(context if context is not None else Context())
    node = NODE_CLASSES[node_name](context=context)
    try:
        # list_parameters keeps the declaration order, which the file follows.
        names = [n for n in node.list_parameters([], ListParameters.Request.DEPTH_RECURSIVE)
                 .names if n not in _BUILT_IN_PARAMETERS]
        out = {}
        for param, desc in zip(node.get_parameters(names), node.describe_parameters(names)):
            value = param.value
            out[param.name] = (list(value) if isinstance(value, (list, tuple, bytes)) or
                               hasattr(value, 'typecode') else value, desc)
        return out
    finally:
        node.destroy_node()
        if owns:
            rclpy.try_shutdown(context=context)


def yaml_value(value) -> str:
    """Return one value as a params file holds it: typed as rcl reads it, strings quoted."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return '.nan'
        if math.isinf(value):
            return '.inf' if value > 0 else '-.inf'
        text = repr(value)   # shortest exact form: the file round-trips bit for bit
        mantissa, e, exponent = text.partition('e')
        if e and '.' not in mantissa:
            text = f'{mantissa}.0e{exponent}'   # "1e-07" would not read as a double
        return text
    if isinstance(value, str):
        # A JSON string is a YAML double-quoted scalar: "y", "none" and "on" stay strings.
        return json.dumps(value)
    if value is None or isinstance(value, (list, tuple)):
        return '[' + ', '.join(yaml_value(v) for v in (value or [])) + ']'
    raise TypeError(f'no YAML form for {value!r}')


def config_yaml(node_name: str) -> str:
    """Return the text of config/<node>.yaml: every parameter at its default, described."""
    lines = [f'# {line}' for line in _CONFIG_HEADERS[node_name]]
    lines += ['# Generated: python -m cnc_friction.client.graph --write-config config',
              "# '/**/' matches the node in any namespace (-r __ns:=/cnc1).",
              f'/**/{node_name}:', '  ros__parameters:']
    for name, (value, desc) in default_parameters(node_name).items():
        note = ' [read-only]' if desc.read_only else ''
        lines.append(f'    {name}: {yaml_value(value)}  # {desc.description}{note}')
    return '\n'.join(lines) + '\n'


def write_config(directory: str) -> list[str]:
    paths = []
    for name in NODE_NAMES:
        path = os.path.join(directory, f'{name}.yaml')
        with open(path, 'w', encoding='utf-8') as f:
            f.write(config_yaml(name))
        paths.append(path)
    return paths


def main(argv=None) -> None:
    import argparse
    parser = argparse.ArgumentParser(description="Write config/*.yaml from the nodes' defaults.")
    parser.add_argument('--write-config', metavar='DIR', required=True)
    for p in write_config(parser.parse_args(argv).write_config):
        print(p)
