"""``ros2 bag info`` (read with rosbags) and ``ros2 bag play [--loop]`` (the project's replay executable)."""
import os
import time
from pathlib import Path

from ros2_common import CliError

_LABEL = '{:<19}'


def _size(num_bytes):
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if num_bytes < 1024 or unit == 'GiB':
            return f'{num_bytes} {unit}' if unit == 'B' else f'{num_bytes:.1f} {unit}'
        num_bytes /= 1024.0
    return f'{num_bytes:.1f} TiB'


def _stamp(ns):
    seconds, nanos = divmod(int(ns), 10**9)
    return f"{time.strftime('%b %e %Y %H:%M:%S', time.localtime(seconds))}.{nanos:09d} ({seconds}.{nanos:09d})"


def _metadata(path):
    """The bag directory's metadata.yaml, or {} (a bare .mcap/.db3 file, or no metadata)."""
    import yaml

    meta_file = path / 'metadata.yaml'
    if not path.is_dir() or not meta_file.is_file():
        return {}
    try:
        with open(meta_file) as f:
            return (yaml.safe_load(f) or {}).get('rosbag2_bagfile_information', {}) or {}
    except (OSError, yaml.YAMLError):
        return {}


def _open_reader(bag):
    from rosbags.rosbag2 import Reader

    path = Path(bag)
    if not path.exists():
        raise CliError(f"Bag '{bag}' does not exist")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as err:   # rosbags' own errors (no metadata, unknown storage, corrupt file)
        detail = ' '.join(str(err).split()) or type(err).__name__
        raise CliError(f"Could not open bag '{bag}': {detail}") from None
    return reader


def cmd_bag_info(args):
    path = Path(args.bag_path)
    reader = _open_reader(args.bag_path)
    try:
        meta = _metadata(path)
        if path.is_dir():
            files = meta.get('relative_file_paths') or sorted(
                p.name for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))
            size = sum((path / f).stat().st_size for f in files if (path / f).is_file())
        else:
            files, size = [path.name], path.stat().st_size
        storage = meta.get('storage_identifier') or {'.mcap': 'mcap', '.db3': 'sqlite3'}.get(
            Path(files[0]).suffix if files else '', 'unknown')
        count = reader.message_count
        # rosbags' end_time is exclusive (last stamp + 1); rosbag2 reports the last stamp
        start, end = (reader.start_time, reader.end_time - 1) if count else (0, 0)
        duration = end - start
        label = _LABEL.format
        print(label('Files:') + ('\n' + ' ' * 19).join(str(f) for f in files))
        print(label('Bag size:') + _size(size))
        print(label('Storage id:') + storage)
        print(label('ROS Distro:') + (reader.ros_distro or meta.get('ros_distro') or 'unknown'))
        print(label('Duration:') + f'{duration // 10**9}.{duration % 10**9:09d}s')
        print(label('Start:') + _stamp(start))
        print(label('End:') + _stamp(end))
        print(label('Messages:') + str(count))
        lines = []
        for conn in sorted(reader.connections, key=lambda c: c.topic):
            fmt = getattr(conn.ext, 'serialization_format', 'cdr')
            lines.append(f'Topic: {conn.topic} | Type: {conn.msgtype} | Count: {conn.msgcount} | '
                         f'Serialization Format: {fmt}')
        print(label('Topic information:') + ('\n' + ' ' * 19).join(lines))
        print(label('Service:') + '0')
        print(label('Service information:'))
    finally:
        reader.close()
    return 0


def cmd_bag_play(args):
    """Delegates to `ros2 run capacity_bringup replay <bag> --ros-args -p rate:=R -p start_delay:=D`."""
    reader = _open_reader(args.bag_path)   # fail here, clearly, on a missing or unreadable bag
    reader.close()
    if args.rate is not None and not args.rate > 0.0:
        raise CliError(f'--rate must be > 0, got {args.rate}')
    if args.delay is not None and not args.delay >= 0.0:
        raise CliError(f'--delay must be >= 0, got {args.delay}')
    ros_args = []
    if args.rate is not None:
        ros_args += ['-p', f'rate:={args.rate}']
    if args.delay is not None:
        ros_args += ['-p', f'start_delay:={args.delay}']
    if args.loop:
        ros_args += ['-p', 'loop:=true']
    argv = [os.path.abspath(args.bag_path)] + (['--ros-args'] + ros_args if ros_args else [])
    return args.run(args.replay_package, args.replay_executable, argv)


def add_parser(verbs):
    bag = verbs.add_parser('bag', help='Various rosbag related sub-commands')
    sub = bag.add_subparsers(dest='bag_verb', metavar='Commands')

    info = sub.add_parser('info', help='Print information about a bag to the screen')
    info.add_argument('bag_path', help='Bag to open')
    info.set_defaults(func=cmd_bag_info)

    play = sub.add_parser('play', help='Play back ROS data from a bag (capacity_bringup replay)')
    play.add_argument('bag_path', help='Bag to open')
    play.add_argument('-r', '--rate', type=float, default=None,
                      help='Rate at which to play back messages; valid range > 0.0 (default: 1.0)')
    play.add_argument('-d', '--delay', type=float, default=None,
                      help='Sleep duration before play, in seconds (default: 1.0)')
    play.add_argument('-l', '--loop', action='store_true', help='enables loop playback when playing a bagfile: '
                      'it starts back at the beginning on reaching the end and plays indefinitely.')
    play.set_defaults(func=cmd_bag_play, replay_package='capacity_bringup', replay_executable='replay')
    return bag
