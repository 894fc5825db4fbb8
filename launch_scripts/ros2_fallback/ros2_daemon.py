"""``ros2 daemon start|stop|status``: a graph cache for the list verbs, as ros2cli's daemon.

A new participant finds the running ones over 0.15 s to ~1.5 s (ros2_common: DISCOVERY_WAIT_S), so a list verb
that discovers the graph itself spins 1.5 s. The daemon is a detached process (``ros2_daemon.py serve``) that
keeps a hidden node in the graph and answers, on a Unix socket of this user and ROS domain, with what that node
sees: ``node list``, ``topic list`` and ``service list`` read it (no rclpy, no discovery wait) once it has been up
for DISCOVERY_WAIT_S. Opt-in: only ``ros2 daemon start`` starts it; ``--no-daemon`` (or no daemon) discovers
directly; ``--spin-time`` applies to the direct way only, as in ros2cli.
"""
import json
import os
import select
import signal
import socket
import subprocess
import sys
import time

from ros2_common import DISCOVERY_WAIT_S, CliError

NODE_NAME = '_ros2cli_daemon'
START_TIMEOUT_S = 15.0


def socket_path():
    """The daemon's socket: one per user and ROS domain."""
    domain = os.environ.get('ROS_DOMAIN_ID') or '0'
    base = os.environ.get('XDG_RUNTIME_DIR') or '/tmp'
    return os.path.join(base, f'ros2-fallback-daemon-{os.getuid()}-{domain}.sock')


def request(what, timeout=2.0):
    """The daemon's answer to ``what`` ('graph', 'stop') as a dict; None when no daemon answers."""
    path = socket_path()
    if not os.path.exists(path):
        return None
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as conn:
            conn.settimeout(timeout)
            conn.connect(path)
            conn.sendall(what.encode() + b'\n')
            data = b''
            while chunk := conn.recv(1 << 16):
                data += chunk
        return json.loads(data)
    except (OSError, ValueError):
        return None


def graph_snapshot(args):
    """The daemon's graph (nodes, topics, services; its own node left out) for a list verb, or None: no daemon,
    or ``--no-daemon``. A daemon up for less than the discovery wait is waited for."""
    if getattr(args, 'no_daemon', False):
        return None
    snap = request('graph')
    if snap is not None and snap['up'] < DISCOVERY_WAIT_S:
        time.sleep(DISCOVERY_WAIT_S - snap['up'])
        snap = request('graph')
    if snap is None:
        return None
    own = f'/{NODE_NAME}/'
    snap['nodes'] = [(name, ns) for name, ns in snap['nodes'] if name != NODE_NAME]
    snap['services'] = [(n, t) for n, t in snap['services'] if not n.startswith(own)]
    return snap


def full_names(snap, include_hidden):
    """'/ns/name' of the snapshot's nodes (hidden ones, '_'-prefixed, only with ``include_hidden``)."""
    return {ns.rstrip('/') + '/' + name for name, ns in snap['nodes'] if include_hidden or not name.startswith('_')}


def _answer(server, graph, started):
    """Answer one connection with the graph as the daemon's node sees it; returns what was asked ('' when the
    client went away: a client's error never stops the daemon)."""
    conn, _ = server.accept()
    with conn:
        try:
            conn.settimeout(2.0)
            what = conn.makefile().readline().strip()
            node = graph.node
            reply = {'pid': os.getpid(), 'up': time.monotonic() - started, 'stopping': what == 'stop',
                     'nodes': node.get_node_names_and_namespaces(),
                     'topics': node.get_topic_names_and_types(),
                     'services': node.get_service_names_and_types()}
            conn.sendall(json.dumps(reply).encode())
            return what
        except OSError:
            return ''


def serve():
    """The daemon itself: a hidden node, the socket, an answer per connection, until 'stop' or SIGINT / SIGTERM."""
    from ros2_common import Graph

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    path = socket_path()
    graph = Graph(NODE_NAME)
    started = time.monotonic()
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        if os.path.exists(path) and request('graph') is None:
            os.unlink(path)                  # a stale socket of a daemon that died
        server.bind(path)
        server.listen(8)
        while True:
            if not select.select([server], [], [], 0.5)[0]:
                continue
            if _answer(server, graph, started) == 'stop':
                break
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        if os.path.exists(path):
            os.unlink(path)
        graph.close()
    return 0


def cmd_daemon_start(args):
    if request('graph') is not None:
        print('The daemon is already running')
        return 0
    subprocess.Popen([sys.executable, os.path.abspath(__file__), 'serve'], stdin=subprocess.DEVNULL,
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, close_fds=True)
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if request('graph') is not None:
            print('The daemon has been started')
            return 0
        time.sleep(0.1)
    raise CliError(f'The daemon did not answer within {START_TIMEOUT_S:g} s')


def cmd_daemon_stop(args):
    reply = request('stop')
    if reply is None:
        print('The daemon is not running')
        return 0
    deadline = time.monotonic() + 10.0
    while _alive(reply['pid']) and time.monotonic() < deadline:
        time.sleep(0.05)
    if _alive(reply['pid']):
        raise CliError(f"The daemon (pid {reply['pid']}) did not stop within 10 s")
    print('The daemon has been stopped')
    return 0


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f'/proc/{pid}/stat') as f:      # a zombie has stopped
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False



def cmd_daemon_status(args):
    print('The daemon is running' if request('graph') is not None else 'The daemon is not running')
    return 0


def add_parser(verbs):
    daemon = verbs.add_parser('daemon', help='Various daemon related sub-commands')
    sub = daemon.add_subparsers(dest='daemon_verb', metavar='Commands')
    for name, func, text in (('start', cmd_daemon_start, 'Start the daemon if it isn\'t running'),
                             ('stop', cmd_daemon_stop, 'Stop the daemon if it is running'),
                             ('status', cmd_daemon_status, 'Output the status of the daemon')):
        sub.add_parser(name, help=text).set_defaults(func=func)
    return daemon


def add_no_daemon(parser):
    parser.add_argument('--no-daemon', action='store_true', help='Do not spawn nor use an already running daemon')


if __name__ == '__main__' and sys.argv[1:] == ['serve']:
    sys.exit(serve())
