"""The suite's Ctrl-C rule for its command-line tools (node_runtime.signals.run_tool: plot_run, plot_polytopes,
render_run, max_mass, capacity_map): Ctrl-C or SIGTERM while the tool works is a clean stop, exit 0,
'<tool>: interrupted', no traceback; the tool's own exit code otherwise."""
import os
import signal
import subprocess
import sys
import time

import pytest

TOOL = '''
import sys, time
def main():
    print('working', flush=True)
    if len(sys.argv) > 1:
        return int(sys.argv[1])
    time.sleep(30)
    return 5
'''


def _start(tmp_path, *args):
    (tmp_path / 'slow_tool.py').write_text(TOOL)
    code = 'import sys; from node_runtime.signals import run_tool; sys.exit(run_tool("slow_tool"))'
    env = {**os.environ, 'PYTHONPATH': f"{tmp_path}:{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.Popen([sys.executable, '-c', code, *args], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_stop_signal_while_the_tool_works_is_a_clean_exit_0(tmp_path, sig):
    proc = _start(tmp_path)
    assert proc.stdout.readline() == 'working\n'
    time.sleep(0.1)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0 and err.strip() == '-c: interrupted', (proc.returncode, err)
    assert 'Traceback' not in err


def test_the_tools_own_exit_code_is_kept(tmp_path):
    proc = _start(tmp_path, '3')
    proc.communicate(timeout=10)
    assert proc.returncode == 3
