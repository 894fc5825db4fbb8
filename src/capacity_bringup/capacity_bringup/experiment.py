"""run_experiment: the simulated dual-arm experiment of the paper, end to end.

For each strategy (adaptive, then the constant 50/50 baseline) it starts the real nodes with
`ros2 run` — the MuJoCo simulation (the robots), both capacity nodes, the load-sharing node, the marker
nodes (``--markers``), the posture nodes (``--posture``) and a bag recorder — runs the scenario in sim time, then reads
the bag back and writes, into ``--out``:

    <strategy>/            the rosbag2 bag (MCAP) of every topic of the run
    <strategy>.png         the paper's Fig. 3 for that run
    summary.json / .md     per strategy: success, reflex events, peak torque ratios, margins, errors
    logs/<strategy>/       each node's log, and the sim's run statistics (dual_panda_sim.run_stats.json)

    ros2 run capacity_bringup run_experiment [--scenario FILE] [--strategy S] [--mass KG] [--out DIR]

Before any node starts it loads and checks the simulation config and the scenario (malformed
files, unreachable poses) and the mass against the pair's capacity along the path (``--force`` runs
it anyway). Ctrl-C or SIGTERM stops every process it started (each runs in its own process group),
finalises the bag (metadata.yaml) and exits 0; bad input: one line on stderr, exit 2.

A run's nodes, their parameters, their start order and the subscribers the sim waits for are the table of
:mod:`capacity_bringup.run_nodes`; :mod:`capacity_bringup.processes` starts and stops them. The summary's
``lockstep_timeouts`` (lockstep waits that timed out: a run that is not reproducible) is the count of the
sim's run statistics file (None if the sim wrote none).
"""
import argparse
import contextlib
import json
import os
import signal
import sys
import time
from pathlib import Path

from capacity_bringup.analysis import Verdict, load_run, summarize
from capacity_bringup.processes import INTERRUPTS, SUPERVISORS, Supervisor, stop_every_supervised
from capacity_bringup.run_nodes import (ARMS, LOCKSTEP_PERIOD, RUN_STATS_FILE, SIM, processes, ready_counts,
                                        run_nodes, stop_stages)
from node_runtime.stamps import stamp_s
from capacity_core.load_sharing import ADAPTIVE, CONSTANT, OPTIMAL, STRATEGIES
from dual_arm_sim.config import load_config, repo_root
from dual_arm_sim.lockstep import is_whole_ms

#: s of wall time: the orchestrator's monitor wakes at most this often while it follows a run (Monitor.spin)
MONITOR_WAKE_PERIOD = 0.05
GROUPS = {'both': (ADAPTIVE, CONSTANT),            # the paper's comparison
          'all': (CONSTANT, ADAPTIVE, OPTIMAL)}


def _parser(root):
    """run_experiment's options (``root``: the repository, for the default config files)."""
    parser = argparse.ArgumentParser(
        prog='run_experiment', description='Run the simulated dual-arm load-carrying experiment '
        '(MuJoCo + capacity nodes + load sharing), record it, plot it, compare the strategies.')
    parser.add_argument('--scenario', type=Path, default=None,
                        help='scenario YAML (default: the one named in --sim-config, '
                             'config/scenarios/fig3_four_poses.yaml)')
    parser.add_argument('--strategy', choices=STRATEGIES + tuple(GROUPS), default='both',
                        help='adaptive (the paper: lambda from capacities), constant (0.5/0.5 baseline), optimal '
                             '(wrench distribution over both arms\' torque polytopes, an LP per tick), both '
                             '(adaptive and constant, default) or all three')
    parser.add_argument('--posture', action='store_true',
                        help='capacity-aware redundancy: a posture_node per arm moves its elbow in the null space '
                             'up its own capacity gradient, off its joint limits (config/posture.yaml)')
    parser.add_argument('--markers', action=argparse.BooleanOptionalAction, default=True,
                        help='run the force polytope marker nodes (per arm and /pair/force_polytope, off the '
                             '40 Hz path; lockstep does not wait for them) and record their MarkerArrays in the '
                             'bags, for Foxglove / RViz (default: on)')
    parser.add_argument('--compose', action=argparse.BooleanOptionalAction, default=True, help='the chain in one '
                        'process, recorder and markers in another (node_runtime.compose); --no-compose: one per node')
    parser.add_argument('--figures', action=argparse.BooleanOptionalAction, default=True,
                        help='draw <strategy>.png per run and comparison.png (matplotlib, 1-2 s of CPU a run); '
                             '--no-figures for runs read only from summary.json and the bags (max_mass\'s probes)')
    parser.add_argument('--video', action='store_true',
                        help='also render <strategy>.mp4 per run and comparison.mp4 (MuJoCo offscreen, from the bags)')
    parser.add_argument('--mass', type=float, default=None,
                        help='object mass in kg, for the simulation and the load-sharing node (default: '
                             'config/object.yaml, 12 kg)')
    parser.add_argument('--true-mass', type=float, default=None,
                        help='the simulated object\'s true mass in kg when it differs from the one the '
                             'load-sharing node assumes (--mass): a model mismatch')
    parser.add_argument('--estimate-mass', action='store_true',
                        help="the load-sharing node weighs the object (mass_source: estimate) through the arms' "
                             'joint torque sensors while the arms stand on their brakes at the start (the sim holds '
                             'them mass_estimate_duration + 0.25 s), instead of being told the mass (--mass)')
    parser.add_argument('--ideal', action='store_true',
                        help='the idealised pair for comparison: ideal robots (no friction, delay, '
                             'rate limit; unlimited brakes; ground-truth state), a 150 N / 25 Nm operator, '
                             'pure hand forces')
    parser.add_argument('--operator', choices=('ideal', 'person'), default=None,
                        help="the simulated operator (default: sim.yaml's operator.model): 'ideal' PD on the true "
                             "state, or 'person' (handle, soft intrinsic impedance, delayed voluntary correction)")
    parser.add_argument('--operator-delay', type=float, default=None, metavar='S',
                        help="the person's reaction time, a multiple of 0.001 s (default: sim.yaml's, 0.18 s)")
    parser.add_argument('--follow', action=argparse.BooleanOptionalAction, default=None,
                        help="the pair's co-manipulation (hold the box, follow a push; sim.yaml controller.follow); "
                             "default: on with --operator person, else sim.yaml's")
    parser.add_argument('--plant-mismatch', type=int, default=None, nargs='?', const=-1, metavar='SEED',
                        help="the simulated links and torque sensors differ from the URDF the nodes use (sim.yaml "
                             "plant_mismatch: masses and centres of mass +-5 %%, sensor offsets +-0.5 Nm), drawn from "
                             "SEED (default: sim.yaml's seed)")
    parser.add_argument('--chain-latency', type=float, default=0.0, metavar='S',
                        help='s of sim time from a state to the use of the setpoints computed from it (the '
                             'capacity chain\'s latency, a multiple of 1 ms up to the 0.025 s period; the sim '
                             'steps that long on the held setpoints while the chain computes). Default 0: '
                             'the setpoints act at the state\'s own time, the sim waiting for them')
    parser.add_argument('--out', type=Path, default=None, help='output folder (default: results/<date-time>)')
    parser.add_argument('--duration', type=float, default=None,
                        help='s of sim time after the brakes release (default, or any value < 0 such as -1: '
                             'the scenario\'s duration); 0: run until Ctrl-C, then stop the nodes and '
                             'analyse the run so far as usual (a second Ctrl-C abandons it)')
    parser.add_argument('--force', action='store_true',
                        help='run even when the check before the start finds that the pair cannot lift the '
                             'mass somewhere on the path (e.g. to see the reflex)')
    parser.add_argument('--sim-config', type=Path, default=root / 'config' / 'sim.yaml', help='simulation YAML')
    parser.add_argument('--object', type=Path, default=None, metavar='FILE',
                        help='object description (mass, size, grasp type, grip force, friction, grasps) for the '
                             'simulation and the load-sharing node instead of the one --sim-config names '
                             '(config/object.yaml)')
    parser.add_argument('--verdict', type=Path, default=root / 'config' / 'verdict.yaml', metavar='FILE',
                        help='the bounds of success (default config/verdict.yaml)')
    parser.add_argument('--config-dir', type=Path, default=root / 'config',
                        help='folder with capacity.yaml and load_sharing.yaml')
    parser.add_argument('--wall-timeout', type=float, default=None,
                        help='give up a run after this many s (wall); default 600, none with --duration 0')
    return parser


def parse_args(argv):
    """run_experiment's arguments, checked (a bad one: one line on stderr, exit 2) and completed: the output
    folder and wall timeout defaults, and from the sim config the object description, the grasp monitor,
    the operator (``--ideal``, ``--operator``, ``--operator-delay``), whether the pair follows, the verdict's bounds."""
    root = Path(repo_root())
    parser = _parser(root)
    args = parser.parse_args(argv)
    if args.plant_mismatch is not None and args.plant_mismatch < -1:
        parser.error(f'--plant-mismatch SEED must be >= 0, got {args.plant_mismatch}')
    for name in ('mass', 'true_mass'):
        value = getattr(args, name)
        if value is not None and not (value > 0.0 and value < float('inf')):
            parser.error(f"--{name.replace('_', '-')} must be > 0 kg, got {value}")
    if args.scenario is not None and not args.scenario.is_file():
        parser.error(f'--scenario {args.scenario}: no such file')
    latency = args.chain_latency
    if not (0.0 <= latency <= LOCKSTEP_PERIOD + 1e-12 and is_whole_ms(latency)):
        parser.error(f'--chain-latency must be a multiple of 0.001 s within [0, {LOCKSTEP_PERIOD:g}], got {latency}')
    if args.out is None:
        args.out = root / 'results' / time.strftime('%Y%m%d-%H%M%S')
    if args.wall_timeout is None:
        args.wall_timeout = float('inf') if args.duration == 0 else 600.0
    if args.object is not None and not args.object.is_file():
        parser.error(f'--object {args.object}: no such file')
    try:   # the grasps the load-sharing node balances the object with: the simulation's own
        config = load_config(str(args.sim_config), None if args.object is None else str(args.object))
    except (ValueError, OSError) as err:
        parser.error(f'--object {args.object}: {err}' if args.object is not None else
                     f'--sim-config {args.sim_config}: {err}')
    args.object_description = config.object_path
    args.grasp_monitor = config.grasp_monitor
    try:
        config = (config.ideal() if args.ideal else config).with_operator(args.operator, args.operator_delay)
        follow = args.follow if args.follow is not None else (True if config.operator.model == 'person' else None)
        if follow is not None:
            config = config.with_follow(follow)
    except ValueError as err:
        parser.error(f'--operator-delay {args.operator_delay}: {err}')
    args.operator_gains = config.operator
    args.follow = config.controller.follow.enabled
    problem = feedback_budget_problem(config.controller, args.config_dir / 'load_sharing.yaml', config.object_path)
    if problem:
        parser.error(problem)
    try:
        args.verdict_bounds = Verdict.from_yaml(args.verdict)
    except (ValueError, OSError) as err:
        parser.error(f'--verdict {args.verdict}: {err}')
    return args


def feedback_budget_problem(gains, load_sharing_path, object_path=None):
    """One line if the controller's feedback may use more than the load-sharing law leaves free, else '': of a joint
    (``controller.feedback_torque_max`` above the law's ``torque_reserve``, from ``load_sharing_path``, else the
    node's default), or of the object's grasp wrench set (the feedback wrench box, ``feedback_wrench_max`` as
    resolved for the grasp, with a support beyond the grasp's ``margin`` on any row). The published margins would
    not hold. An unbounded feedback wrench (``.inf``, the default) promises nothing and is not checked."""
    import numpy as np
    import yaml

    from capacity_ros.load_sharing_node import PARAMETERS
    from node_runtime.params import params_file_section

    try:
        section = params_file_section(yaml.safe_load(Path(load_sharing_path).read_text()) or {}, '/load_sharing_node')
    except (OSError, yaml.YAMLError) as err:
        return f'{load_sharing_path}: {err}'
    reserve = float(section.get('torque_reserve', PARAMETERS['torque_reserve'][0]))
    budget = float(max(gains.feedback_budget))
    if budget > reserve + 1e-12:
        return (f'controller.feedback_torque_max ({budget:g} Nm) exceeds the load-sharing law\'s torque_reserve '
                f'({reserve:g} Nm, {load_sharing_path}): the controller\'s feedback could use torque '
                'the law publishes as margin; raise torque_reserve or lower feedback_torque_max')
    if object_path is None:
        return ''
    import capacity_core

    grasp = capacity_core.load_object_description(object_path).grasp
    try:
        box = np.asarray(gains.for_grasp(grasp).feedback_wrench_max, dtype=float)
    except ValueError as err:
        return f'{err} ({object_path})'
    if np.all(np.isfinite(box)):
        used = capacity_core.grasp_wrench_set(grasp).box_usage(box)
        if used > grasp.margin + 1e-9:
            return (f'controller.feedback_wrench_max {box.tolist()} can use {used:.3f} of the grasp wrench set, more '
                    f'than the grasp\'s margin ({grasp.margin:g}, grasp.{grasp.type}.margin of {object_path}) leaves '
                    'free; raise the margin, lower feedback_wrench_max or set it to auto')
    return ''


class Monitor:
    """A small rclpy node of the orchestrator: readiness checks and the progress line."""

    def __init__(self):
        import rclpy
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile

        from capacity_msgs.msg import LoadShare, ReflexEvent
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        self.rclpy = rclpy
        # Ctrl-C / SIGTERM are the orchestrator's (Interrupts): they must not shut ROS down under it.
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node('experiment_monitor')
        self.sim_time = 0.0
        self.share = None
        self.reflexes = []
        subs = [self.node.create_subscription(Clock, '/clock', self._on_clock, 10),
                self.node.create_subscription(LoadShare, '/load_share', self._on_share, 10)]
        latched = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for arm in ARMS:
            subs.append(self.node.create_subscription(ReflexEvent, f'/{arm}/reflex', self.reflexes.append, latched))
        # the lean wait on these four (node_runtime.spin), the executor only for the rest every 0.25 s: a
        # spin_once per message rebuilt the executor's wait set each time (~1/3 of the orchestrator's CPU)
        from node_runtime.spin import InputWait, new_executor
        self._inputs = InputWait(self.node, subs)
        self._executor = new_executor(self.node)
        self._next_serve = 0.0

    def _on_clock(self, msg):
        self.sim_time = stamp_s(msg.clock)

    def _on_share(self, msg):
        self.share = msg

    def spin(self, seconds, until=None):
        """Spin for ``seconds``, or less once ``until()`` is true (checked every 0.1 s). Wakes at most every
        :data:`MONITOR_WAKE_PERIOD` and takes what arrived meanwhile: the progress line needs only the latest clock
        and split, and a wake-up per message (two per lockstep boundary) took CPU from the chain it watches."""
        from node_runtime.spin import serve_ready

        deadline = time.monotonic() + seconds
        check = time.monotonic() + 0.1
        while (now := time.monotonic()) < deadline:
            if now >= self._next_serve:
                self._next_serve = now + 0.25
                serve_ready(self._executor, self.node.context)
            if self._inputs.wait(min(0.05, deadline - now)):
                time.sleep(max(0.0, min(MONITOR_WAKE_PERIOD - (time.monotonic() - now), deadline - time.monotonic())))
            if until is not None and time.monotonic() >= check:
                if until():
                    return
                check = time.monotonic() + 0.1

    def ready(self, counts):
        """Every node of the run is up and subscribed: ``counts`` {topic: subscribers} (run_nodes.ready_counts)."""
        return all(self.node.count_subscribers(topic) >= n for topic, n in counts.items())

    def reset(self):
        self.sim_time, self.share, self.reflexes[:] = 0.0, None, []

    def close(self):
        with contextlib.suppress(Exception):
            self._executor.shutdown(timeout_sec=0.0)
        with contextlib.suppress(Exception):
            self.node.destroy_node()
        self.rclpy.try_shutdown()


def run_strategy(strategy, args, monitor):
    """Run one strategy: start the nodes of its table (:func:`capacity_bringup.run_nodes.run_nodes`), follow
    the run, stop them, summarise the bag; returns (summary dict, figure path)."""
    bag = args.out / strategy
    log_dir = args.out / 'logs' / strategy
    nodes = run_nodes(strategy, args, bag, log_dir)
    first, last = stop_stages(nodes)   # the sim first, the recorder last (it records until then)
    run = Supervisor(log_dir, first=first, last=last)
    monitor.reset()
    print(f'[{strategy}] starting nodes (logs: {run.log_dir})', flush=True)
    sim = _start_nodes(strategy, run, nodes, monitor)
    _follow(strategy, args, run, sim, monitor)
    cpu, unclean = _stop(strategy, args, run, sim, monitor)
    return _summarize(strategy, args, run, bag, cpu, unclean)


def _start_nodes(strategy, run, nodes, monitor):
    """Start the rows in their order, the sim once every other node is up and subscribed (at most 60 s);
    returns the sim's Popen."""
    # MUJOCO_GL=disable: no node renders, and `import mujoco` otherwise loads its GLFW context (~0.3-0.7 s
    # of every sim start); a MUJOCO_GL of the user's is kept
    env = {'PYTHONUNBUFFERED': '1', 'MUJOCO_GL': os.environ.get('MUJOCO_GL', 'disable')}
    sim = next(n for n in nodes if n.role == SIM)
    for proc in processes(nodes):
        if sim not in proc.members:
            run.start(proc.name, proc.command(), env)
    counts = ready_counts(nodes)
    deadline = time.monotonic() + 60.0
    while not monitor.ready(counts):
        monitor.spin(0.1)
        if run.failed() or time.monotonic() > deadline:
            failed = run.failed()
            run.stop_all()
            why = f'a node failed at start-up: {run.causes(failed)}' if failed else 'nodes did not come up in 60 s'
            raise RuntimeError(f'[{strategy}] {why} (logs: {run.log_dir})')
    # the sim itself waits until the subscribers its row counts (min_state_subscribers ...) are matched
    return run.start(sim.name, sim.command(), env)


def _follow(strategy, args, run, sim, monitor):
    """The progress line until the sim ends, a node fails or ``--wall-timeout`` passes; with ``--duration 0``
    a Ctrl-C stops the sim and the run is analysed as usual."""
    t0 = time.monotonic()
    tty = sys.stdout.isatty()
    period = 0.5 if tty else 5.0    # one line per 5 s in logs, a live line on a terminal
    while sim.poll() is None:
        try:
            # the progress line every period; the loop ends as soon as the simulation has (not up to a
            # period later: 2.5 s on average per run in a log)
            monitor.spin(period, until=lambda: sim.poll() is not None)
        except KeyboardInterrupt:
            if args.duration != 0:
                raise
            # --duration 0 runs until Ctrl-C: stop the simulation, then analyse the run as usual.
            print(f'\n[{strategy}] Ctrl-C: stopping the simulation at sim t = {monitor.sim_time:.2f} s '
                  '(Ctrl-C again abandons the run)', flush=True)
            with INTERRUPTS.deferred():
                run.stop('dual_panda_sim')
            INTERRUPTS.received = None   # that Ctrl-C was the end of the run, handled: not a stop of the tool
            break
        wall = time.monotonic() - t0
        share = monitor.share
        lam = f'{share.shares[0]:.2f}' if share is not None else '-'
        fmax = f'{share.total_capacity:.0f} N' if share is not None else '-'
        print(f'{chr(13) if tty else ""}[{strategy}] sim t = {monitor.sim_time:6.2f} s  wall {wall:5.1f} s  '
              f'RTF {monitor.sim_time / max(wall, 1e-9):4.1f}x  lambda {lam}  F_max {fmax}  '
              f'reflexes {len(monitor.reflexes)}   ', end='' if tty else '\n', flush=True)
        if run.failed() or wall > args.wall_timeout:
            break
    if tty:
        print(flush=True)


def _stop(strategy, args, run, sim, monitor):
    """Stop every node after the run; RuntimeError if the run itself is broken. Returns (CPU s per process
    before the stop, {node: exit code} of the nodes that did not stop cleanly)."""
    timed_out = sim.poll() is None
    monitor.spin(1.0)   # the recorder drains the last messages
    failed_during_run = set(run.failed())   # exited non-zero before being told to stop
    cpu = run.cpu_seconds()
    codes = run.stop_all()
    if timed_out:
        raise RuntimeError(f'[{strategy}] the simulation did not finish within {args.wall_timeout} s '
                           f'(see {run.log_dir})')
    bad = {n: c for n, c in codes.items() if c not in (0, -signal.SIGINT)}
    if bad.keys() & (failed_during_run | set(run.last)):   # the run itself is broken (the recorder's process too)
        raise RuntimeError(f'[{strategy}] {run.causes(bad)} (logs: {run.log_dir})')
    # A node that exited uncleanly only when stopped after the run (hung on Ctrl-C and killed, or a
    # crash in its shutdown) did its part; the run and its bag stand, and the summary says so.
    unclean = dict(bad)
    for n, c in unclean.items():
        print(f'warning: [{strategy}] {n} did not stop cleanly after the run (exit {c}; its log has the '
              f'Python stack: {run.log_dir / (n + ".log")})', file=sys.stderr, flush=True)
    return cpu, unclean


def read_run_stats(path):
    """The sim's run statistics (the JSON object dual_panda_sim writes to its ``run_stats_file``), or None
    if there is none (a sim that was killed writes none)."""
    try:
        stats = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return stats if isinstance(stats, dict) else None


def _summarize(strategy, args, run, bag, cpu, unclean):
    """The run's summary from its bag and the sim's run statistics, and its figure: (summary, figure path)."""
    # A Ctrl-C while the bag is read and summarised takes effect after it (a few s), then stops as at any other
    # moment: raised inside rclpy's deserialisation (a pybind call) it came out as a TypeError traceback.
    with INTERRUPTS.deferred():
        series = load_run(bag)
        model = load_config(str(args.sim_config), args.object_description).model
        true_mass = args.true_mass or args.mass or model.obj.mass
        summary = summarize(series, tau_max=_panda_limits(), weight=true_mass * 9.81, grasp_type=model.grasp.type,
                            slip_max_mm=args.grasp_monitor.slip_max_mm, slip_max_deg=args.grasp_monitor.slip_max_deg,
                            verdict=args.verdict_bounds, operator_force_max=args.operator_gains.force_max,
                            operator_torque_max=args.operator_gains.torque_max)
        summary['true_mass'] = float(true_mass)
        summary['mass_source'] = 'estimate' if args.estimate_mass else 'given'
        summary['ideal'] = bool(args.ideal)
        summary['chain_latency'] = float(args.chain_latency)
        summary['operator_model'] = args.operator_gains.model
        summary['pair_follows'] = bool(args.follow)
        summary['plant_mismatch'] = args.plant_mismatch is not None
        summary['operator_delay'] = (float(args.operator_gains.person.delay) if args.operator_gains.model == 'person'
                                     else 0.0)
        # Lockstep waits that timed out make a run non-reproducible: the sim counts every one in its run
        # statistics (None: the sim wrote none)
        timeouts = (read_run_stats(run.log_dir / RUN_STATS_FILE) or {}).get('lockstep_timeouts')
        summary['lockstep_timeouts'] = timeouts if isinstance(timeouts, int) else None
        if summary['lockstep_timeouts'] is None:
            print(f'warning: [{strategy}] no run statistics from the simulation ({run.log_dir / RUN_STATS_FILE}): '
                  'lockstep timeouts unknown', file=sys.stderr, flush=True)
        summary['unclean_stops'] = {n: int(c) for n, c in unclean.items()}
        summary['cpu_seconds'] = cpu    # per process, at the end of the run (before the stop)
        if not args.figures:
            return summary, None
        from capacity_bringup.plot import plot_run   # matplotlib: only once a run is summarised (0.7 s of imports)

        figure = plot_run(series, args.out / f'{strategy}.png')
    return summary, figure


def _panda_limits():
    import capacity_core

    robot = capacity_core.load_robot('panda')
    return dict(zip(robot.joint_names, robot.tau_max.tolist()))


def _peak_text(arm, ratios, events):
    """An arm's peak torque ratio (and joint); an arm stopped before it was ever commanded says so."""
    if max(ratios.values(), default=0.0) > 0.0:
        return f'{arm}: {max(ratios.values()):.2f} ({max(ratios, key=ratios.get)})'
    stops = [e for e in events if e['arm'] == arm]
    if stops:
        first = min(stops, key=lambda e: e['time'])
        who = 'the supervisor' if first.get('reason') == 'supervisor' else 'its reflex'
        return f"{arm}: stopped by {who} at {first['time']:.3f} s before any torque"
    return f'{arm}: no torque commanded'


def write_summary(out, summaries):
    (out / 'summary.json').write_text(json.dumps(summaries, indent=2, default=float) + '\n')
    lines = ['# Dual-arm experiment summary', '',
             '| strategy | success | reflex events | peak torque ratio (arm: joint) | min capacity margin [N] '
             '| max object error [m] | max orientation error / tilt [deg] | object dropped '
             '| operator max force [N] / torque [Nm] | operator weight share | operator force / torque saturated '
             '| 0.5 G infeasible [s] '
             '| lambda range | grasp: failure, max slip [mm / deg], max wrench ratio |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for name, s in summaries.items():
        peaks = ', '.join(_peak_text(arm, j, s['reflex_events']) for arm, j in s['peak_torque_ratio'].items())
        events = '; '.join(_event_text(e) for e in s['reflex_events']) or 'none'
        lam = '–'.join(f'{v:.2f}' for v in s['lambda_range'])
        lines.append(f"| {name} | {'yes' if s['success'] else 'NO'} | {events} | {peaks} | "
                     f"{s['min_capacity_margin']:.1f} | {s['max_object_error']:.4f} | "
                     f"{s['max_orientation_error_deg']:.2f} / {s['max_object_tilt_deg']:.2f} | "
                     f"{'YES' if s['object_dropped'] else 'no'} | {s['max_operator_force']:.1f} / "
                     f"{s['max_operator_torque']:.2f} | {100 * s['operator_weight_share']:.1f} % | "
                     f"{100 * s['operator_force_saturation']:.1f} % / {100 * s['operator_torque_saturation']:.1f} % | "
                     f"{s['half_split_infeasible_time']:.2f} | {lam} | {_grasp_text(s)} |")
    lines += ['', 'Bags: ' + ', '.join(f"`{s['bag']}`" for s in summaries.values()), '']
    (out / 'summary.md').write_text('\n'.join(lines))


def _grasp_text(s):
    if s.get('grasp_failure') is None:
        return 'not recorded'
    return (f"{s['grasp_type']}: {s['grasp_failure']}, {s['max_grasp_slip_mm']:.2f} / {s['max_grasp_slip_deg']:.2f}, "
            f"{s['max_grasp_wrench_ratio']:.2f}")


def _event_text(e):
    units = {'torque_limit': 'Nm', 'joint_position_limit': 'rad', 'joint_velocity_limit': 'rad/s'}
    if e.get('reason') == 'supervisor':
        return f"t={e['time']:.3f} s {e['arm']} stopped by the supervisor"
    return (f"t={e['time']:.3f} s {e['arm']} {e['joint']} {e.get('reason', 'torque_limit')} "
            f"{e['demanded']:.3f}/{e['limit']:.3f} {units.get(e.get('reason'), 'Nm')}")


def verdict(summary):
    """One line: success, or every criterion that failed (the summary's ``failures``, with the reflex and the grasp
    in detail)."""
    if summary['success']:
        return 'success'
    why = []
    for reason in summary.get('failures', []):
        if reason.startswith('reflex') and summary['reflex_events']:
            why.append(f"reflex: {_event_text(summary['reflex_events'][0])}")
        elif reason.startswith('grasp '):
            at = summary.get('grasp_failure_time')
            why.append(f"grasp {summary['grasp_failure']}" + (f' at t={at:.3f} s' if at is not None else '') +
                       f" (max slip {summary['max_grasp_slip_mm']:.1f} mm / {summary['max_grasp_slip_deg']:.1f} deg, "
                       f"max grasp wrench ratio {summary['max_grasp_wrench_ratio']:.2f})")
        else:
            why.append(reason)
    if summary['object_dropped']:
        why.append('the object came down onto the operator')
    return 'FAILED (' + '; '.join(why or ['see summary.json']) + ')'


def preflight(args, strategies):
    """Load and check the sim config and the scenario, and the mass against the pair's capacity along the path
    (as far as ``--duration`` goes), before any node starts. Returns (problems, notes): problems stop the run unless
    ``--force``; a ValueError (one line) is an input no run can use (malformed file, unreachable pose)."""
    import numpy as np
    import yaml

    from capacity_bringup.capacity_check import load_inputs, max_lift_with_moments, pose_at, scenario_capacities

    true_mass = args.true_mass if args.true_mass is not None else args.mass
    config, scenario = load_inputs(None if args.scenario is None else str(args.scenario), str(args.sim_config),
                                   true_mass, args.object_description)
    try:
        until = args.duration if args.duration is not None and 0 < args.duration < scenario.duration else None
        caps = scenario_capacities(config, scenario, carriable=False, until=until)   # the run's path, capacities only
    except ValueError as err:      # an unreachable pose: no strategy can be blamed for it
        raise ValueError(f'{err}; no strategy can run this scenario (check the poses with '
                         '`ros2 run capacity_bringup capacity_check <scenario>`)') from err
    mass, weight = config.model.obj.mass, caps.weight
    g = weight / mass
    total, ts = caps.path.total, caps.path.t
    k = int(np.argmin(total))
    problems, notes = [], []
    if total[k] < weight:
        line = (f'the pair can lift at most {total[k] / g:.1f} kg at {pose_at(scenario, ts[k])} '
                f'(t = {ts[k]:.2f} s): the arms\' vertical capacities sum to {total[k]:.1f} N = '
                f'{total[k] / weight:.2f} G for the {mass:g} kg object')
        import capacity_core

        grasp_set = capacity_core.grasp_wrench_set(capacity_core.load_object_description(config.object_path).grasp)
        bound, kb = max_lift_with_moments(caps, np.unique(np.r_[np.arange(0, ts.size, 5), k]), grasp_set)
        for strategy in strategies:
            if strategy != 'optimal':
                problems.append(f'[{strategy}] {line}')
            elif bound < weight:      # not even with any hand moments (an upper bound of the LP split)
                problems.append(f'[optimal] the pair can lift at most {bound / g:.1f} kg at '
                                f'{pose_at(scenario, ts[kb])} (t = {ts[kb]:.2f} s), even with hand moments')
            else:                     # hand moments and sideways forces can carry more than the sum
                notes.append(f'[optimal] {line}; with hand moments (at most {bound / g:.1f} kg) it may still carry it')
        if len(problems) < len(strategies):   # a strategy of the comparison may carry it: a comparison
            notes += [f'{p} (expected to fail)' for p in problems]
            problems = []
        elif args.posture:   # the prediction is for the fixed posture; the posture nodes move the elbows
            notes += [f'{p} at the fixed posture; --posture may raise it' for p in problems]
            problems = []
    if 'constant' in strategies and not any(p.startswith('[constant]') for p in problems):
        try:
            from node_runtime.params import params_file_section
            ls = params_file_section(yaml.safe_load((args.config_dir / 'load_sharing.yaml').read_text()),
                                     '/load_sharing_node')
            arms, shares = ls.get('arms', list(ARMS)), ls.get('constant_shares', [0.5, 0.5])
        except (OSError, yaml.YAMLError, KeyError, TypeError):
            arms, shares = list(ARMS), [0.5, 0.5]
        for arm, share in zip(arms, shares):
            if arm not in caps.path.capacity:
                continue
            cap = caps.path.capacity[arm]
            j = int(np.argmin(cap - share * weight))
            if cap[j] < share * weight:
                notes.append(f'[constant] {arm} can carry at most {cap[j]:.1f} N < {share:g} G = '
                             f'{share * weight:.1f} N at {pose_at(scenario, ts[j])} (t = {ts[j]:.2f} s): '
                             'the constant split is expected to trip its reflex')
    return problems, notes


def main(argv=None):
    """Exit codes: 0 done (or stopped by Ctrl-C / SIGTERM), 1 a run failed, 2 bad input."""
    # A simulated experiment has no reason to talk to other machines (the network rule).
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    INTERRUPTS.install()
    try:
        return _main(argv)
    except KeyboardInterrupt as err:
        return _interrupted(str(err) or 'SIGINT')
    except (RuntimeError, TypeError):
        # a Ctrl-C raised inside a pybind11 call (rclpy converting a taken message) comes out as pybind's
        # RuntimeError / TypeError ("Unable to convert call argument"): still the Ctrl-C it was (seen in CI)
        if INTERRUPTS.received:
            return _interrupted(INTERRUPTS.received)
        stop_every_supervised()
        raise
    except Exception:
        stop_every_supervised()      # whatever went wrong, no node of the run is left running
        raise


def _interrupted(signame):
    """Ctrl-C / SIGTERM: stop every process started (sim, chain, recorder last), report the bags."""
    stop_every_supervised()   # each process: SIGINT, SIGKILL after 10 s; signals ignored until done
    procs = sum(len(run.procs) for run in SUPERVISORS)
    bags = []
    for run in SUPERVISORS:
        for proc in run.procs.values():   # the recorder's process: its output:= parameter
            for bag in (a.split(':=', 1)[1] for a in proc.args if str(a).startswith('output:=')):
                closed = (Path(bag) / 'metadata.yaml').is_file()
                bags.append(f"{bag} ({'closed, metadata.yaml written' if closed else 'NOT closed'})")
    print(f'\ninterrupted ({signame}): stopped the {procs} processes started'
          + (f'; bags: {", ".join(bags)}' if bags else ''), file=sys.stderr, flush=True)
    return 0


def _main(argv):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    strategies = GROUPS.get(args.strategy, (args.strategy,))
    for strategy in strategies:
        if (args.out / strategy).exists():
            print(f'error: {args.out / strategy} exists; choose another --out', file=sys.stderr)
            return 2
    try:
        problems, notes = preflight(args, strategies)
    except ValueError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    for note in notes:
        print(f'note: {note}', flush=True)
    if problems:
        if not args.force:
            for problem in problems:
                print(f'error: {problem}', file=sys.stderr)
            print('error: the run would fail for that reason; --force runs it anyway (e.g. to see the reflex)',
                  file=sys.stderr)
            return 2
        for problem in problems:
            print(f'warning (--force): {problem}', flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    monitor = Monitor()
    summaries = {}
    try:
        for strategy in strategies:
            summary, figure = run_strategy(strategy, args, monitor)
            summaries[strategy] = summary
            print(f'[{strategy}] {verdict(summary)}' + (f'; figure {figure}' if figure else ''), flush=True)
    except RuntimeError as err:
        if INTERRUPTS.received:     # a Ctrl-C inside a pybind11 call (see main)
            raise KeyboardInterrupt(INTERRUPTS.received) from err
        stop_every_supervised()
        print(f'error: {err}', file=sys.stderr)
        return 1
    finally:
        monitor.close()
        if summaries:
            write_summary(args.out, summaries)
    if len(summaries) > 1 and args.figures:
        from capacity_bringup.plot import plot_comparison

        plot_comparison({s: args.out / s for s in summaries}, args.out / 'comparison.png')
        print(f"comparison figure {args.out / 'comparison.png'}", flush=True)
    if args.video:
        render_videos(args, list(summaries))
    print((args.out / 'summary.md').read_text())
    return 0


def render_videos(args, strategies):
    """<strategy>.mp4 for every run and comparison.mp4 side by side (from the bags)."""
    from capacity_bringup.render import BackendUnavailable, RenderError, render_comparison, render_run

    try:
        for strategy in strategies:
            info = render_run(args.out / strategy, args.out / f'{strategy}.mp4', sim_config=str(args.sim_config))
            print(f"[{strategy}] video {args.out / f'{strategy}.mp4'}: {info['frames']} frames, "
                  f"{info['render_fps']:.0f} frames/s rendered", flush=True)
        if len(strategies) > 1:
            render_comparison({s: args.out / s for s in strategies}, args.out / 'comparison.mp4',
                              sim_config=str(args.sim_config))
            print(f"video {args.out / 'comparison.mp4'}", flush=True)
    except (RenderError, BackendUnavailable) as err:
        print(f'warning: no video: {err}', file=sys.stderr)


if __name__ == '__main__':
    sys.exit(main())
