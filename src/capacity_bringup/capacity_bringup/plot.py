"""The paper's Fig. 3 from a recorded bag, and the strategies side by side.

    ros2 run capacity_bringup plot_run <bag> [<out.png>]

Three panels over sim time:

* top: the vertical hand forces the load-sharing node commands (setpoints f_1, f_2), the operator's
  vertical force on the object (``/object/operator_wrench``), and, after a reflex, what the arm really
  applies: its motors are off (``/<arm>/commanded_torque`` effort 0), so the setpoint is drawn dotted
  and the arm's force at 0 N;
* middle: the capacities f_i,max and F_max = sum f_i,max, 0.5 G and G; red where a 50/50 split is
  infeasible for an arm (the arm's curve and a band), hatched where G > F_max (the pair cannot carry);
* bottom: the shares lambda_i and, for the optimal strategy, the carriable mass on a twin axis.

Vertical markers: the scenario's poses (where the operator's target, ``/object/target_pose``, stops
moving: pose 1..n), the reflexes (solid red) and supervisor stops (dashed); reflexes within
:data:`REFLEX_MERGE_FRACTION` of the run share one label. Legends sit right of the panels, so they
never cover a curve.

Library: :func:`make_figure` (a matplotlib Figure, for tests and notebooks), :func:`plot_run`
(one run to a PNG), :func:`plot_comparison` (several runs side by side to one PNG).
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use('Agg')   # headless
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backend_bases import FigureCanvasBase  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.transforms import ScaledTranslation  # noqa: E402

from capacity_bringup.analysis import DROP_HEIGHT, RunSeries, load_run  # noqa: E402
from node_runtime.stamps import header_s  # noqa: E402

__all__ = ['make_figure', 'plot_run', 'plot_comparison', 'pose_markers', 'reflex_groups', 'main']

GRAVITY = 9.81                  # m/s^2, to show the demand M g as a mass
REFLEX_MERGE_FRACTION = 0.01    # reflexes closer than this fraction of the run share one label
POSE_MOVE_TOL = 1e-6            # m (and quaternion units) per sample: the target is holding still
POSE_MIN_HOLD = 0.1             # s: shorter stops are not poses
MOTOR_OFF_EFFORT = 1e-6         # Nm: every joint's effort below this = motors off
COLORS = ['tab:blue', 'tab:orange', 'tab:green', 'tab:purple']
OPERATOR_COLOR = 'tab:brown'
MASS_COLOR = 'tab:purple'
INFEASIBLE_HALF = dict(color='red', alpha=0.10, lw=0)
INFEASIBLE_PAIR = dict(facecolor='none', edgecolor='0.35', hatch='///', lw=0)
REFLEX_STYLE = dict(color='red', lw=1.5, ls='-')
SUPERVISOR_STYLE = dict(color='darkred', lw=1.5, ls='--')
POSE_STYLE = dict(color='0.45', lw=0.9, ls=':')


# ------------------------------------------------------------------------------------ series helpers
def _stamp(msg):
    return header_s(msg)


def _spans(t, mask):
    """[(t_start, t_end)] of the runs of True in mask (sampled at t)."""
    spans, start = [], None
    for k, value in enumerate(mask):
        if value and start is None:
            start = t[k]
        if not value and start is not None:
            spans.append((start, t[k]))
            start = None
    if start is not None:
        spans.append((start, t[-1]))
    return spans


def pose_markers(t, position, quat=None, tol=POSE_MOVE_TOL, min_hold=POSE_MIN_HOLD):
    """Where the operator's target stops moving: [(t_arrive, t_leave, 'pose k')].

    ``t`` (k,), ``position`` (k, 3), ``quat`` (k, 4) optional. A hold is a run of samples over which
    the target moves less than ``tol`` per sample, lasting at least ``min_hold`` s. Holds at the same
    place (within 1 mm) get the same pose number; numbers count distinct places in order of arrival.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(position, dtype=float).reshape(len(t), -1)
    if quat is not None:
        x = np.hstack((x, np.asarray(quat, dtype=float).reshape(len(t), -1)))
    if len(t) < 2:
        return []
    still = np.linalg.norm(np.diff(x, axis=0), axis=1) <= tol       # sample k -> k+1
    places, out = [], []
    k = 0
    while k < len(still):
        if not still[k]:
            k += 1
            continue
        start = k
        while k < len(still) and still[k]:
            k += 1
        if t[k] - t[start] < min_hold:
            continue
        p = x[start, :3]
        number = next((i for i, q in enumerate(places) if np.linalg.norm(p - q) < 1e-3), None)
        if number is None:
            places.append(p)
            number = len(places) - 1
        out.append((float(t[start]), float(t[k]), f'pose {number + 1}'))
    return out


def reflex_groups(reflexes, tol):
    """Reflex events (dicts with 'time') grouped when within ``tol`` s of the group's first one."""
    groups = []
    for r in sorted(reflexes, key=lambda r: (r['time'], r.get('reason') == 'supervisor')):
        if groups and r['time'] - groups[-1][0]['time'] <= tol:
            groups[-1].append(r)
        else:
            groups.append([r])
    return groups


def _reflex_line(r):
    reason = r.get('reason') or 'torque_limit'
    if reason == 'supervisor':
        return f"{r['arm']} stopped by the supervisor"
    unit = {'torque_limit': 'Nm', 'joint_position_limit': 'rad', 'joint_velocity_limit': 'rad/s'}.get(reason, '')
    what = {'torque_limit': 'torque', 'joint_position_limit': 'position',
            'joint_velocity_limit': 'velocity'}.get(reason, reason)
    digits = 1 if unit == 'Nm' else 3
    return (f"{r['arm']} reflex, {r['joint']} {what}: "
            f"{r['demanded']:.{digits}f} {unit} (limit {r['limit']:.{digits}f})")


def _extras(run):
    """What the figure needs beyond the RunSeries' own series: the largest commanded joint torque per sample
    (0: motors off; the joint states' effort is the torque sensors', non-zero under the brakes), the carriable
    mass, the target's poses (all read with the run: the bag is not opened again). Missing series are empty."""
    out = {'effort': {}, 'carriable': (np.zeros(0), np.zeros(0)), 'target': run.target}
    for arm in run.arms:
        t, effort, names = run.commanded.get(arm, (np.zeros(0), np.zeros((0, 0)), []))
        if len(t) and effort.shape[1]:
            out['effort'][arm] = (t, np.abs(effort).max(axis=1))
    if run.carriable_mass is not None and run.share_t is not None:
        out['carriable'] = (run.share_t, run.carriable_mass)
    return out


def _as_run(run_or_bag):
    if isinstance(run_or_bag, RunSeries):
        return run_or_bag
    return load_run(Path(run_or_bag))


def _outcome(run):
    if not run.reflexes:
        text = 'no reflex'
    else:
        first = min(run.reflexes, key=lambda r: r['time'])
        arms = sorted({r['arm'] for r in run.reflexes})
        text = f"reflex at t = {first['time']:.3f} s ({', '.join(arms)} stopped)"
    height = run.object_height_error
    if height is not None and len(height) and np.nanmin(height) < -DROP_HEIGHT:
        text += ', object dropped'
    return text


def _title(run):
    strategy = run.strategy or 'unknown'
    title = (f'{strategy} load sharing: M = {run.demand / GRAVITY:.1f} kg, '
             f'G = M g = {run.demand:.1f} N; {_outcome(run)}')
    name = Path(run.bag).name
    if name and name != strategy:
        title += f' [bag {name}]'
    return title


# ------------------------------------------------------------------------------------ drawing
def _draw(axes, run, extras, column_title=None, ylabels=True):
    """Draw one run into three axes (top, middle, bottom). Returns the twin axis (or None)."""
    if run.share_t is None or not len(run.share_t):
        raise ValueError(f'{run.bag}: no /load_share messages, nothing to plot')
    t, demand = run.share_t, run.demand
    half = 0.5 * demand
    total = run.capacities.sum(axis=1)
    span = max(float(t[-1] - t[0]), 1e-9)
    # After the pair stops (the first reflex; the supervisor stops the other arm), the capacities are those of
    # arms sagging on their brakes: drawn grey, and no band says the stopped pair could not carry.
    t_pair = min((r['time'] for r in run.reflexes), default=np.inf)
    live = t <= t_pair
    poses = pose_markers(*extras['target']) if extras['target'] is not None else []
    _draw_bands_and_markers(axes, run, t, half, total, live, poses)
    _draw_forces(axes[0], run, extras, t, half, column_title, ylabels)
    _draw_capacities(axes[1], run, t, half, total, live, ylabels)
    twin = _draw_shares(axes[2], run, extras, ylabels)
    _draw_labels(axes[0], run, t, span, poses)
    left = min([t[0]] + [p[0] for p in poses])
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.set_xlim(left, t[-1])
    return twin


def _draw_bands_and_markers(axes, run, t, half, total, live, poses):
    """Bands (50/50 split, pair infeasible) and vertical markers (poses, reflexes), on every panel."""
    half_spans = _spans(t, np.any(run.capacities < half, axis=1) & live)
    pair_spans = _spans(t, (total < run.demand) & live)
    for ax in axes:
        for a, b in half_spans:
            ax.axvspan(a, b, **INFEASIBLE_HALF, gid='half-infeasible')
        for a, b in pair_spans:
            ax.axvspan(a, b, **INFEASIBLE_PAIR, gid='pair-infeasible')
        for t_pose, _, _ in poses:
            ax.axvline(t_pose, **POSE_STYLE, gid='pose-marker')
        for r in run.reflexes:
            style = SUPERVISOR_STYLE if r.get('reason') == 'supervisor' else REFLEX_STYLE
            ax.axvline(r['time'], **style, gid='reflex-marker')


def _draw_forces(ax, run, extras, t, half, column_title, ylabels):
    """Top panel: setpoints, what the arms really do after a reflex, the operator."""
    for i, arm in enumerate(run.arms):
        stops = [r['time'] for r in run.reflexes if r['arm'] == arm]
        t_stop = min(stops) if stops else np.inf
        before = t <= t_stop
        ax.plot(t[before], run.setpoints[before, i], color=COLORS[i], lw=1.6,
                label=f'$f_{i + 1}$ setpoint ({arm})')
        if np.isfinite(t_stop):
            # dotted, phase-shifted per arm: equal setpoints stay visible side by side
            ax.plot(t[~before], run.setpoints[~before, i], color=COLORS[i], lw=1.4,
                    ls=(1.5 * i, (1.5, 1.5 * len(run.arms) - 1.5)), zorder=2.5,
                    label=f'$f_{i + 1}$ setpoint after the stop (not applied)')
            if arm in extras['effort']:
                te, effort = extras['effort'][arm]
                off = (te >= t_stop - 1e-9) & (effort < MOTOR_OFF_EFFORT)
                if off.any():
                    ax.plot(te[off], np.zeros(off.sum()), color=COLORS[i], lw=3.5, alpha=0.55,
                            solid_capstyle='butt', gid='motors-off',
                            label=f'$f_{i + 1}$ applied: motors off ({arm} commanded torque 0)')
    op_t, op_f, _ = run.operator
    if len(op_t):
        ax.plot(op_t, op_f[:, 2], color=OPERATOR_COLOR, lw=1.2, label='operator $F_z$ on the object')
    ax.axhline(half, color='k', ls='--', lw=1, label='0.5 G', zorder=1.5)
    if ylabels:
        ax.set_ylabel('vertical hand force [N]')
    if column_title:
        ax.set_title(column_title, fontsize=10, pad=14)


def _draw_capacities(ax, run, t, half, total, live, ylabels):
    """Middle panel: the arms' capacities and their sum (grey once the pair has stopped)."""
    for i, arm in enumerate(run.arms):
        ax.plot(t[live], run.capacities[live, i], color=COLORS[i], lw=1.4, label=f'$f_{{{i + 1},max}}$ ({arm})')
    for cap in run.capacities.T:
        low = np.where((cap < half) & live, cap, np.nan)
        if np.isfinite(low).any():
            ax.plot(t, low, color='red', lw=3.0, alpha=0.8, solid_capstyle='butt',
                    label='$f_{i,max}$ < 0.5 G: 50/50 split infeasible')
    ax.plot(t[live], total[live], color='k', lw=2, label='$F_{max} = \\sum_i f_{i,max}$')
    if not live.all():
        stopped = ~live | (t == t[live][-1] if live.any() else ~live)
        for k, cap in enumerate([*run.capacities.T, total]):
            ax.plot(t[stopped], cap[stopped], color='0.65', lw=1.0, gid='stopped-capacity',
                    label=None if k else 'after the pair stopped: arms on their brakes')
    ax.axhline(half, color='k', ls='--', lw=1, label='0.5 G')
    ax.axhline(run.demand, color='0.4', ls='-.', lw=1, label='G = M g')
    ax.set_ylim(bottom=0.0)
    if ylabels:
        ax.set_ylabel('capacity [N]')


def _draw_shares(ax, run, extras, ylabels):
    """Bottom panel: shares, and on a twin axis the optimal strategy's carriable mass (the twin, or None)."""
    t, demand = run.share_t, run.demand
    for i, arm in enumerate(run.arms):
        ax.plot(t, run.shares[:, i], color=COLORS[i], lw=1.4, label=f'$\\lambda_{i + 1}$ ({arm})')
    ax.axhline(0.5, color='k', ls='--', lw=1, label='$\\lambda$ = 0.5')
    ax.set_ylim(0.0, 1.0)
    if ylabels:
        ax.set_ylabel('share $\\lambda$')
    ax.set_xlabel('sim time [s]')
    twin = None
    ct, cm = extras['carriable']
    if run.strategy == 'optimal' and len(ct) and np.isfinite(cm).any():
        twin = ax.twinx()
        twin.plot(ct, cm, color=MASS_COLOR, lw=1.2, label='carriable mass (optimal LP)')
        twin.axhline(demand / GRAVITY, color=MASS_COLOR, ls=':', lw=1,
                     label=f'M = {demand / GRAVITY:.1f} kg')
        twin.set_ylim(0.0, 1.1 * max(np.nanmax(cm), demand / GRAVITY))
        twin.set_ylabel('carriable mass [kg]', color=MASS_COLOR)
        twin.tick_params(axis='y', colors=MASS_COLOR)
    return twin


def _draw_labels(top, run, t, span, poses):
    """Labels: poses above the top panel, reflexes inside it (one label per simultaneous group)."""
    groups = reflex_groups(run.reflexes, REFLEX_MERGE_FRACTION * span)
    for t_pose, _, name in poses:
        top.annotate(name, (t_pose, 1.0), xycoords=('data', 'axes fraction'), xytext=(2, 2),
                     textcoords='offset points', fontsize=8, color='0.3', va='bottom', ha='left',
                     gid='pose-label')
    placed = []
    for group in groups:
        t0 = group[0]['time']
        level = sum(1 for p in placed if t0 - p < 0.35 * span) % 3   # stagger labels close in time
        placed.append(t0)
        text = f't = {t0:.3f} s\n' + '\n'.join(_reflex_line(r) for r in group)
        right = t0 > t[0] + 0.6 * span
        top.annotate(text, (t0, 0.97 - 0.3 * level), xycoords=('data', 'axes fraction'),
                     xytext=(-4 if right else 4, 0), textcoords='offset points', fontsize=7.5,
                     color='darkred', va='top', ha='right' if right else 'left', gid='reflex-label',
                     bbox=dict(boxstyle='round,pad=0.25', fc='white', ec='red', alpha=0.85, lw=0.6))


def _has_poses(axes):
    return any(line.get_gid() == 'pose-marker' for ax in axes for line in ax.lines)


def _band_handles(runs, has_poses):
    """Legend entries of what some run shows: {row: [handles]} (markers on top, bands in the middle)."""
    top, middle = [], []
    reasons = {r.get('reason') for run in runs for r in run.reflexes}
    if reasons - {'supervisor'}:
        top.append(Line2D([], [], **REFLEX_STYLE, label='reflex (the arm stops, motors off)'))
    if 'supervisor' in reasons:
        top.append(Line2D([], [], **SUPERVISOR_STYLE, label='supervisor stop (the other arm stopped)'))
    if has_poses:
        top.append(Line2D([], [], **POSE_STYLE, label="pose k: the operator's target arrives"))
    if any(np.any(r.capacities < 0.5 * r.demand) for r in runs):
        middle.append(Patch(**INFEASIBLE_HALF, label='0.5 G infeasible for an arm'))
    if any(np.any(r.capacities.sum(axis=1) < r.demand) for r in runs):
        middle.append(Patch(**INFEASIBLE_PAIR, label='G > $F_{max}$: the pair cannot carry'))
    return {0: top, 1: middle}


def _place_legends(grid, twins, bands):
    """One legend per row, right of the row's last axis (outside every panel)."""
    for row in range(grid.shape[0]):
        anchor = grid[row, -1]
        sources = list(grid[row]) + ([tw for tw in twins if tw is not None] if row == 2 else [])
        gap = 0.75 if row == 2 and twins[-1] is not None else 0.1    # inches: clear the twin's axis
        handles, labels = [], []
        for a in sources:
            for h, lab in zip(*a.get_legend_handles_labels()):
                if lab not in labels and not lab.startswith('_'):
                    handles.append(h)
                    labels.append(lab)
        for h in bands.get(row, []):
            handles.append(h)
            labels.append(h.get_label())
        fig = anchor.figure
        anchor.legend(handles, labels, loc='upper left', bbox_to_anchor=(1.0, 1.0),
                      bbox_transform=anchor.transAxes + ScaledTranslation(gap, 0, fig.dpi_scale_trans),
                      fontsize=8, borderaxespad=0.0, frameon=False)


def make_figure(run_or_bag):
    """The figure of one run (a :class:`~capacity_bringup.analysis.RunSeries` or a bag path)."""
    run = _as_run(run_or_bag)
    fig, axes = plt.subplots(3, 1, figsize=(12.5, 9), sharex=True, constrained_layout=True)
    try:
        twin = _draw(axes, run, _extras(run))
        _place_legends(np.asarray(axes).reshape(3, 1), [twin], _band_handles([run], _has_poses(axes)))
        fig.suptitle(_title(run), fontsize=11)
    except Exception:
        plt.close(fig)
        raise
    return fig


def plot_run(run, out_path):
    """Write the figure of a run (RunSeries or bag path) to ``out_path`` (PNG); returns out_path."""
    fig = make_figure(run)
    try:
        fig.savefig(out_path, dpi=110)
    finally:
        plt.close(fig)
    return out_path


def make_comparison_figure(bags):
    """Several runs side by side: ``bags`` maps a column title (e.g. the strategy) to a
    RunSeries or a bag path; columns in the dict's order, rows as in :func:`make_figure`."""
    if not bags:
        raise ValueError('plot_comparison: no runs given')
    runs = {name: _as_run(b) for name, b in bags.items()}
    n = len(runs)
    fig, axes = plt.subplots(3, n, figsize=(4.6 * n + 3.2, 9), sharex=True, sharey='row',
                             constrained_layout=True, squeeze=False)
    try:
        twins = []
        for col, (name, run) in enumerate(runs.items()):
            twins.append(_draw(axes[:, col], run, _extras(run), ylabels=col == 0,
                               column_title=f'{name}\n{_outcome(run)}'))
        # one carriable-mass scale for the whole row
        live = [tw for tw in twins if tw is not None]
        if len(live) > 1:
            top = max(tw.get_ylim()[1] for tw in live)
            for tw in live:
                tw.set_ylim(0.0, top)
        _place_legends(axes, twins, _band_handles(list(runs.values()), _has_poses(axes.ravel())))
        demands = sorted({round(r.demand, 1) for r in runs.values()})
        fig.suptitle('load sharing strategies compared: G = M g = '
                     + ', '.join(f'{d:.1f}' for d in demands) + ' N', fontsize=11)
    except Exception:
        plt.close(fig)
        raise
    return fig


def plot_comparison(bags, out):
    """Write the strategies side by side to ``out`` (PNG); ``bags``: {name: bag path or RunSeries}
    (e.g. {'constant': out/'constant', 'adaptive': ..., 'optimal': ...}). Returns ``out``."""
    fig = make_comparison_figure(bags)
    try:
        fig.savefig(out, dpi=100)
    finally:
        plt.close(fig)
    return out


# ------------------------------------------------------------------------------------ command line
USAGE = 'usage: plot_run <bag> [<out.png>]'


def _first_line(exc):
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _fail(message):
    print(f'plot_run: error: {message}', file=sys.stderr)
    return 2


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if '--ros-args' in argv:
        argv = argv[:argv.index('--ros-args')]
    if argv and argv[0] in ('-h', '--help'):
        print(USAGE + '\n\n' + __doc__.strip().split('\n\n')[0])
        return 0
    if not 1 <= len(argv) <= 2:
        print(USAGE, file=sys.stderr)
        return 2
    bag = Path(argv[0])
    out = Path(argv[1]) if len(argv) == 2 else bag.with_name(bag.name + '.png')
    if not bag.exists():
        return _fail(f'no such bag: {bag}')
    if not (bag / 'metadata.yaml').is_file():
        return _fail(f'{bag} is not a rosbag2 bag (a directory with metadata.yaml)')
    if not out.parent.is_dir():
        return _fail(f'output folder {out.parent} does not exist')
    if out.suffix.lower().lstrip('.') not in FigureCanvasBase.get_supported_filetypes():
        return _fail(f'{out}: unknown image format {out.suffix!r} (use .png, .pdf or .svg)')
    try:
        run = load_run(bag)
    except Exception as exc:   # not a bag, unreadable, unknown message types
        return _fail(f'cannot read bag {bag}: {_first_line(exc)}')
    try:
        plot_run(run, out)
    except ValueError as exc:
        return _fail(_first_line(exc))
    except OSError as exc:
        return _fail(f'cannot write {out}: {exc.strerror or exc}')
    print(out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
