"""The nodes of a run as data (capacity_bringup.run_nodes): the start order and the subscriber counts the
sim waits for follow from the table; the sim's lockstep timeouts reach the summary from its run statistics."""
import json

import pytest

ARMS = ('left_arm', 'right_arm')


def _table(tmp_path, *options):
    from capacity_bringup.experiment import parse_args
    from capacity_bringup.run_nodes import run_nodes

    args = parse_args([*options, '--out', str(tmp_path / 'out')])
    return run_nodes('adaptive', args, tmp_path / 'out' / 'adaptive', tmp_path / 'out' / 'logs' / 'adaptive')


def _sim_parameters(nodes):
    sim = next(n for n in nodes if n.name == 'dual_panda_sim')
    return {name: str(value) for name, value in sim.parameters}


# joint_states per arm: capacity node, recorder (+ posture node, + polytope markers); /clock: 2 capacity
# nodes, load sharing, recorder (+ 2 posture nodes; the marker nodes draw on their samples' stamps, off /clock);
# capacity: load sharing, recorder (+ pair markers)
@pytest.mark.parametrize('options, state, clock, capacity, posture', [
    ((), 3, 4, 3, False),
    (('--no-markers',), 2, 4, 2, False),
    (('--posture', '--no-markers'), 3, 6, 2, True),
    (('--posture',), 4, 6, 3, True)], ids=['markers', 'no_markers', 'posture', 'posture_markers'])
def test_the_sim_waits_for_the_subscribers_the_table_has(tmp_path, options, state, clock, capacity, posture):
    from capacity_bringup.run_nodes import ready_counts, stop_stages

    nodes = _table(tmp_path, *options)
    p = _sim_parameters(nodes)
    assert (p['min_state_subscribers'], p['min_clock_subscribers']) == (str(state), str(clock))
    assert p['wait_for_posture_targets'] == str(posture)
    # every row but the sim's: the orchestrator waits for the same counts before it starts the sim
    counts = ready_counts(nodes)
    assert counts == {**{f'/{a}/joint_states': state for a in ARMS}, '/clock': clock,
                      **{f'/{a}/capacity': capacity for a in ARMS}}
    # the recorder starts first and stops last, the sim starts last and stops first
    names = [n.name for n in nodes]
    assert names[0] == 'bag_recorder' and names[-1] == 'dual_panda_sim'
    assert names.index('load_sharing_node') == len(names) - 2
    assert stop_stages(nodes) == (['dual_panda_sim'], ['observers'])
    assert (('posture_node_left_arm' in names) == posture
            and ('pair_polytope_markers' in names) == ('--no-markers' not in options))


def test_a_row_is_its_ros2_run_command_line(tmp_path):
    nodes = {n.name: n for n in _table(tmp_path, '--posture')}
    cmd = nodes['capacity_node_left_arm'].command()
    assert cmd[:5] == ['ros2', 'run', 'capacity_ros', 'capacity_node', '--ros-args']
    assert cmd[5:7] == ['-r', '__ns:=/left_arm'] and cmd[7] == '--params-file' and cmd[8].endswith('capacity.yaml')
    assert cmd[9:] == ['-p', 'use_sim_time:=true', '-p', 'trigger:=joint_state']
    sim = nodes['dual_panda_sim'].command()
    assert sim[-2:] == ['-p',
                        f"run_stats_file:={tmp_path / 'out' / 'logs' / 'adaptive' / 'dual_panda_sim.run_stats.json'}"]


@pytest.mark.parametrize('options, chain, observers', [
    ((), ['capacity_node_left_arm', 'capacity_node_right_arm', 'load_sharing_node'],
     ['bag_recorder', 'polytope_markers_left_arm', 'polytope_markers_right_arm', 'pair_polytope_markers']),
    (('--posture', '--no-markers'), ['capacity_node_left_arm', 'posture_node_left_arm', 'capacity_node_right_arm',
                                     'posture_node_right_arm', 'load_sharing_node'], ['bag_recorder'])],
    ids=['markers', 'posture'])
def test_the_chain_and_the_observers_are_one_process_each(tmp_path, options, chain, observers):
    """By default three processes: the recorder's and the markers' (started first, stopped last), the chain's,
    the sim's alone (started last, stopped first); each composed row keeps its own ros2 run arguments."""
    from capacity_bringup.run_nodes import processes

    nodes = _table(tmp_path, *options)
    procs = processes(nodes)
    assert [(p.name, [m.name for m in p.members]) for p in procs] == [
        ('observers', observers), ('chain', chain), ('dual_panda_sim', ['dual_panda_sim'])]
    chain_proc = procs[1]
    cmd = chain_proc.command()
    assert cmd[:4] == ['ros2', 'run', 'capacity_bringup', 'compose']
    expected = []
    for member in chain_proc.members:
        expected += [member.module, *member.command()[4:], '--']
    assert cmd[4:] == expected
    assert expected[0] == 'capacity_ros.capacity_node' and expected[1:4] == ['--ros-args', '-r', '__ns:=/left_arm']
    assert procs[2].command() == nodes[-1].command()       # a process of one row is its own ros2 run line
    alone = _table(tmp_path, '--no-compose', *options)
    assert [p.name for p in processes(alone)] == [n.name for n in alone]


def test_unequal_arms_are_refused():
    from capacity_bringup.run_nodes import CHAIN, NodeSpec, _sim_start_counts

    with pytest.raises(ValueError, match='different subscriber counts'):
        _sim_start_counts([NodeSpec('c', 'p', 'e', CHAIN, subscribes=('/left_arm/joint_states',))])


def test_the_sims_lockstep_timeouts_reach_the_summary(tmp_path, capsys):
    """_summarize (the end of run_strategy) takes lockstep_timeouts from the sim's run statistics file, and
    says when there is none (a killed sim writes none)."""
    from test_plot import write_bag

    from capacity_bringup.experiment import _summarize, parse_args, read_run_stats
    from capacity_bringup.run_nodes import RUN_STATS_FILE

    class Run:
        log_dir = tmp_path / 'logs'

    Run.log_dir.mkdir()
    args = parse_args(['--out', str(tmp_path)])
    bag = write_bag(tmp_path / 'adaptive', strategy='adaptive')
    (Run.log_dir / RUN_STATS_FILE).write_text(json.dumps({'lockstep_timeouts': 3, 'sim_time': 1.0}))
    summary, figure = _summarize('adaptive', args, Run, bag, cpu={}, unclean={})
    assert summary['lockstep_timeouts'] == 3 and figure.is_file()
    # the synthetic bag has no grasp states: the run's grasp (config/object.yaml's fixture) was not monitored
    assert any(f.startswith('no grasp state recorded (the fixture grasp') for f in summary['failures'])
    assert 'lockstep timeouts unknown' not in capsys.readouterr().err
    (Run.log_dir / RUN_STATS_FILE).unlink()
    summary, _ = _summarize('adaptive', args, Run, bag, cpu={}, unclean={})
    assert summary['lockstep_timeouts'] is None and 'lockstep timeouts unknown' in capsys.readouterr().err
    (Run.log_dir / RUN_STATS_FILE).write_text('{"lockstep_timeouts": ')      # cut short
    assert read_run_stats(Run.log_dir / RUN_STATS_FILE) is None
