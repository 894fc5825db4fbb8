"""The paper's Fig. 3 from a recorded bag: applied forces, capacities, lambda, infeasible 50/50 spans.

    ros2 run dual_arm_sim plot_run <bag> [<out.png>]
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use('Agg')   # headless
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dual_arm_sim.analysis import load_run  # noqa: E402

__all__ = ['plot_run', 'main']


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


def plot_run(run, out_path):
    """Write the figure of a :class:`~dual_arm_sim.analysis.RunSeries` to ``out_path`` (PNG)."""
    if run.share_t is None:
        raise ValueError(f'{run.bag}: no /load_share messages, nothing to plot')
    t, half = run.share_t, 0.5 * run.demand
    fig, axes = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True, constrained_layout=True)
    colors = ['tab:blue', 'tab:orange', 'tab:green', 'tab:purple']
    infeasible = _spans(t, np.any(run.capacities < half, axis=1))
    for ax in axes:
        for a, b in infeasible:
            ax.axvspan(a, b, color='red', alpha=0.12, lw=0)
        for r in run.reflexes:
            ax.axvline(r['time'], color='red', lw=1.5)
    ax = axes[0]
    for i, arm in enumerate(run.arms):
        ax.plot(t, run.setpoints[:, i], color=colors[i], label=f'$f_{i + 1}$ {arm}')
    ax.axhline(half, color='k', ls='--', lw=1, label='0.5 G')
    ax.set_ylabel('applied force [N]')
    ax.set_title(f'{run.strategy} strategy, M g = {run.demand:.1f} N — {Path(run.bag).name}')
    ax = axes[1]
    for i, arm in enumerate(run.arms):
        ax.plot(t, run.capacities[:, i], color=colors[i], label=f'$f_{{{i + 1},max}}$ {arm}')
    ax.plot(t, run.capacities.sum(axis=1), color='k', lw=2, label='$F_{max}$')
    ax.axhline(half, color='k', ls='--', lw=1, label='0.5 G')
    ax.axhline(run.demand, color='gray', ls=':', lw=1, label='G')
    ax.set_ylabel('capacity [N]')
    ax = axes[2]
    ax.plot(t, run.shares[:, 0], color=colors[0], label=f'$\\lambda$ ({run.arms[0]})')
    ax.axhline(0.5, color='k', ls='--', lw=1, label='0.5')
    ax.set_ylim(0.0, 1.0)
    ax.set_ylabel('$\\lambda$')
    ax.set_xlabel('sim time [s]')
    for r in run.reflexes:
        axes[0].annotate(f"reflex {r['arm']} {r['joint']}\n{r['demanded']:.1f}/{r['limit']:.0f} Nm",
                         (r['time'], axes[0].get_ylim()[1]), color='red', fontsize=8, va='top', ha='left')
    handles = [matplotlib.patches.Patch(color='red', alpha=0.12, label='0.5 G infeasible for an arm')]
    for ax in axes:
        ax.grid(alpha=0.3)
        h, _ = ax.get_legend_handles_labels()
        ax.legend(handles=h + (handles if ax is axes[1] else []), loc='upper right', fontsize=8)
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return out_path


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if not 1 <= len(argv) <= 2:
        print('usage: plot_run <bag> [<out.png>]', file=sys.stderr)
        return 2
    bag = Path(argv[0])
    out = Path(argv[1]) if len(argv) == 2 else bag.with_name(bag.name + '.png')
    plot_run(load_run(bag), out)
    print(out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
