"""The nodes of one experiment run as data: a table of :class:`NodeSpec` rows, and what follows from it.

:func:`run_nodes` writes the table of one strategy's run: the bag recorder, the force polytope marker
nodes (``--markers``), per arm the capacity node (and the posture node, ``--posture``), the load-sharing
node, and the simulation, whose start-up parameters are derived from the rows before it:

- ``min_state_subscribers``: how many rows subscribe each arm's ``joint_states`` (the same for every arm);
- ``min_clock_subscribers``: how many rows subscribe ``/clock``;
- ``wait_for_posture_targets``: whether a posture node is a row that lockstep waits for.

The sim starts once every such subscriber is matched: counting fewer lets it start before a capacity
node is matched (a lost first tick). :func:`start_order` is the order the rows start in (the recorder
first, so it records everything; the simulation last, once every subscriber is there);
:func:`stop_stages` the names the supervisor stops first (the simulation) and last (the recorder);
:func:`ready_counts` the subscriber counts the orchestrator waits for before it starts the simulation.
Each row's :meth:`NodeSpec.command` is its ``ros2 run`` command line: remapped namespace, params files,
then the ``-p`` parameters in the table's order. :func:`processes` groups the rows into processes: by default the
chain's rows in one, the recorder's and the markers' in another (:data:`COMPOSED`, node_runtime.compose), each row
with its own arguments; ``--no-compose``: a process per row.
"""
import dataclasses
import math
from pathlib import Path
from typing import Dict, Optional, Tuple

ARMS = ('left_arm', 'right_arm')
LOCKSTEP_PERIOD = 0.025   # s: one boundary per capacity tick (40 Hz); passed to the sim
LOCKSTEP_TIMEOUT = 10.0   # s wall: a deterministic run waits for each split rather than continue with held setpoints
RECORDER, OBSERVER, CHAIN, SIM = 'recorder', 'observer', 'chain', 'sim'   # roles, in start order
RUN_STATS_FILE = 'dual_panda_sim.run_stats.json'   # in the run's log folder: the sim's run statistics
#: run_experiment's processes (node_runtime.compose): the chain in one, the recorder and the markers in another, the
#: sim alone; each delivery to another process costs the 2-core lockstep loop a middleware wake-up there
COMPOSED = {CHAIN: 'chain', RECORDER: 'observers', OBSERVER: 'observers'}

__all__ = ['ARMS', 'LOCKSTEP_PERIOD', 'LOCKSTEP_TIMEOUT', 'RUN_STATS_FILE', 'RECORDER', 'OBSERVER', 'CHAIN', 'SIM',
           'COMPOSED', 'NodeSpec', 'ProcessSpec', 'processes', 'run_nodes', 'start_order', 'stop_stages',
           'subscriber_counts', 'ready_counts', 'start_hold', 'posture_per_boundary']


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    """One node of a run.

    ``name``: its process (and log) name; ``namespace``: ``-r __ns:=`` (None: the root); ``params_files``:
    ``--params-file`` each; ``parameters``: ``-p name:=value`` each, in order (values as ``str()`` writes
    them); ``subscribes``: the topics of the start-up checks it subscribes (``/<arm>/joint_states`` and
    ``/clock``, which the sim waits for, ``/<arm>/capacity``, which the orchestrator waits for too);
    ``lockstep_waits``: whether the sim's lockstep boundary waits for what it computes; ``role``: recorder,
    observer, chain or sim (the start order, see the module doc); ``process``: the name of the process it shares
    with the rows of the same name (None: a process of its own, named as the row)."""

    name: str
    package: str
    executable: str
    role: str
    namespace: Optional[str] = None
    params_files: Tuple[Path, ...] = ()
    parameters: Tuple[Tuple[str, object], ...] = ()
    subscribes: Tuple[str, ...] = ()
    lockstep_waits: bool = False
    process: Optional[str] = None

    @property
    def module(self):
        """The node's Python module (its COMPONENT, for node_runtime.compose)."""
        return f'{self.package}.{self.executable}'

    def ros_args(self):
        args = [] if self.namespace is None else ['-r', f'__ns:={self.namespace}']
        for path in self.params_files:
            args += ['--params-file', str(path)]
        for name, value in self.parameters:
            args += ['-p', f'{name}:={value}']
        return args

    def command(self):
        return ['ros2', 'run', self.package, self.executable, '--ros-args', *self.ros_args()]


@dataclasses.dataclass(frozen=True)
class ProcessSpec:
    """One process of a run: a row alone (its ``ros2 run``), or rows composed in one process (``ros2 run
    capacity_bringup compose``, node_runtime.compose: each row's arguments its own)."""

    name: str
    members: Tuple[NodeSpec, ...]

    def command(self):
        if len(self.members) == 1:
            return self.members[0].command()
        cmd = ['ros2', 'run', 'capacity_bringup', 'compose']
        for member in self.members:
            cmd += [member.module, '--ros-args', *member.ros_args(), '--']
        return cmd


def processes(nodes):
    """The processes of ``nodes``, in the rows' order: the rows of one ``process`` together, where the first is."""
    groups: Dict[str, list] = {}
    for node in nodes:
        groups.setdefault(node.process or node.name, []).append(node)
    return [ProcessSpec(name, tuple(rows)) for name, rows in groups.items()]


def subscriber_counts(nodes):
    """{topic: how many of ``nodes`` subscribe it} over their ``subscribes``."""
    counts: Dict[str, int] = {}
    for node in nodes:
        for topic in node.subscribes:
            counts[topic] = counts.get(topic, 0) + 1
    return counts


def ready_counts(nodes):
    """{topic: subscribers} the orchestrator waits for before it starts the sim: every row's but the sim's."""
    return subscriber_counts([n for n in nodes if n.role != SIM])


def start_order(nodes):
    """The rows by role (recorder, observers, chain, sim), in table order within a role."""
    rank = {RECORDER: 0, OBSERVER: 1, CHAIN: 2, SIM: 3}
    return sorted(nodes, key=lambda n: rank[n.role])


def stop_stages(nodes):
    """(processes stopped first: the sim's, processes stopped last: the recorder's); the rest in between, at once."""
    procs = processes(nodes)
    return ([p.name for p in procs if any(n.role == SIM for n in p.members)],
            [p.name for p in procs if any(n.role == RECORDER for n in p.members)])


def _sim_start_counts(nodes):
    """(min_state_subscribers, min_clock_subscribers, wait_for_posture_targets) the rows ``nodes`` give the sim."""
    counts = subscriber_counts(nodes)
    state = {counts.get(f'/{arm}/joint_states', 0) for arm in ARMS}
    if len(state) != 1:
        raise ValueError(f'the arms\' joint_states have different subscriber counts {sorted(state)}: the sim '
                         'waits for one count on every arm')
    posture = any(n.lockstep_waits for n in nodes if n.executable == 'posture_node')
    return state.pop(), counts.get('/clock', 0), posture


def run_nodes(strategy, args, bag, log_dir):
    """The table of one strategy's run (``args``: run_experiment's parsed arguments), in start order.
    ``bag``: the recorder's output; ``log_dir``: where the sim writes its run statistics (RUN_STATS_FILE)."""
    cfg = args.config_dir
    sim_time = (('use_sim_time', 'true'),)
    clock, states = ('/clock',), tuple(f'/{arm}/joint_states' for arm in ARMS)
    capacities = tuple(f'/{arm}/capacity' for arm in ARMS)
    nodes = [NodeSpec('bag_recorder', 'capacity_bringup', 'bag_recorder', RECORDER,
                      parameters=sim_time + (('output', bag), ('record_markers', bool(args.markers))),
                      subscribes=states + clock + capacities)]
    if args.markers:    # off the 40 Hz path: lockstep does not wait for them
        # drawn at 10 Hz of the samples' (capacities') stamps, on arrival, off /clock: exactly one MarkerArray per
        # 0.1 s of sim time, the same in every run (a timer of sim time skipped periods on a loaded machine)
        grid = (('trigger', 'stamp_grid'),)
        for arm in ARMS:
            nodes.append(NodeSpec(f'polytope_markers_{arm}', 'capacity_ros', 'polytope_markers', OBSERVER,
                                  namespace=f'/{arm}', params_files=(cfg / 'polytope_markers.yaml',),
                                  parameters=grid, subscribes=(f'/{arm}/joint_states',)))
        nodes.append(NodeSpec('pair_polytope_markers', 'capacity_ros', 'pair_polytope_markers', OBSERVER,
                              parameters=grid + (('object_description', args.object_description),),
                              subscribes=capacities))
    for arm in ARMS:
        # Lockstep: the sim publishes one joint state per 25 ms boundary, so trigger:=joint_state gives
        # exactly one capacity per boundary, from exactly that sample (whatever /clock's arrival order).
        nodes.append(NodeSpec(f'capacity_node_{arm}', 'capacity_ros', 'capacity_node', CHAIN, namespace=f'/{arm}',
                              params_files=(cfg / 'capacity.yaml',),
                              parameters=sim_time + (('trigger', 'joint_state'),),
                              subscribes=(f'/{arm}/joint_states',) + clock, lockstep_waits=True))
        if args.posture:
            # Lockstep: one posture target per 25 ms boundary sample (trigger:=joint_state), which the sim
            # waits for (wait_for_posture_targets), so --posture runs reproduce. posture.yaml's gain and
            # max_step are per update at its rate_hz (10 Hz): scaled to 40 updates/s they keep its speed.
            nodes.append(NodeSpec(f'posture_node_{arm}', 'capacity_ros', 'posture_node', CHAIN, namespace=f'/{arm}',
                                  params_files=(cfg / 'posture.yaml',),
                                  parameters=sim_time + (('trigger', 'joint_state'),)
                                  + posture_per_boundary(cfg / 'posture.yaml', arm),
                                  subscribes=(f'/{arm}/joint_states',) + clock, lockstep_waits=True))
    if args.estimate_mass:
        mass = (('mass_source', 'estimate'),)
    else:
        mass = () if args.mass is None else (('object_mass', args.mass),)
    nodes.append(NodeSpec('load_sharing_node', 'capacity_ros', 'load_sharing_node', CHAIN,
                          params_files=(cfg / 'load_sharing.yaml',),
                          parameters=sim_time + (('strategy', strategy),) + mass
                          + (('object_description', args.object_description), ('hand_moments', not args.ideal)),
                          subscribes=clock + capacities, lockstep_waits=True))
    nodes.append(_sim_node(args, nodes, log_dir))
    if args.compose:
        nodes = [dataclasses.replace(n, process=COMPOSED.get(n.role)) for n in nodes]
    return start_order(nodes)


def _sim_node(args, nodes, log_dir):
    """The simulation's row: lockstep, its start-up waits derived from ``nodes`` (the rest of the run)."""
    state, clock, posture = _sim_start_counts(nodes)
    true_mass = args.true_mass if args.true_mass is not None else args.mass
    p = [('sim_config', args.sim_config), ('lockstep', 'true'), ('lockstep_period', LOCKSTEP_PERIOD),
         ('min_state_subscribers', state), ('min_clock_subscribers', clock),
         ('lockstep_timeout', LOCKSTEP_TIMEOUT), ('ideal', args.ideal)]
    p += [] if true_mass is None else [('object_mass', true_mass)]
    p += [('wait_for_posture_targets', posture), ('lockstep_latency', args.chain_latency),
          ('object_description', args.object_description), ('operator_model', args.operator_gains.model),
          ('operator_delay', args.operator_gains.person.delay),
          ('follow', 'enabled' if args.follow else 'disabled')]
    if args.estimate_mass:
        # braked while the pair weighs the object, every boundary's capacities awaited (a reproducible weighing)
        p += [('start_hold', start_hold(args.config_dir / 'load_sharing.yaml')), ('pace_start_hold', 'true')]
    if args.plant_mismatch is not None:
        p += [('plant_mismatch', 'enabled'), ('plant_mismatch_seed', args.plant_mismatch)]
    if args.scenario is not None:
        p.append(('scenario', args.scenario))
    if args.duration is not None:
        p.append(('duration', args.duration))
    p.append(('run_stats_file', Path(log_dir) / RUN_STATS_FILE))
    return NodeSpec('dual_panda_sim', 'dual_arm_sim', 'dual_panda_sim', SIM, parameters=tuple(p))


def start_hold(load_sharing_yaml):
    """s the simulated arms stay braked while the load-sharing node weighs the object: its
    mass_estimate_duration (default 0.25 s) + 0.25 s (the brakes settle in ~0.1 s), on the lockstep grid."""
    import yaml

    from node_runtime.params import params_file_section

    section = params_file_section(yaml.safe_load(Path(load_sharing_yaml).read_text()), '/load_sharing_node')
    duration = float(section.get('mass_estimate_duration', 0.25))
    return math.ceil((duration + 0.25) / LOCKSTEP_PERIOD - 1e-9) * LOCKSTEP_PERIOD


def posture_per_boundary(posture_yaml, arm):
    """``(name, value)`` overrides that give a posture node updating at every lockstep boundary the speed
    its params file sets at ``rate_hz``: ``gain`` and ``max_step`` are per update, so both scale by
    ``rate_hz * LOCKSTEP_PERIOD``."""
    import yaml

    from capacity_ros.posture_node import PARAMETERS
    from node_runtime.params import params_file_section
    with open(posture_yaml) as f:
        params = params_file_section(yaml.safe_load(f), f'/{arm}/posture_node')
    value = {k: float(params.get(k, PARAMETERS[k][0])) for k in ('rate_hz', 'gain', 'max_step')}
    scale = value['rate_hz'] * LOCKSTEP_PERIOD
    return (('gain', value['gain'] * scale), ('max_step', value['max_step'] * scale))
