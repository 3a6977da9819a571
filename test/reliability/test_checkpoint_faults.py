"""Checkpoint faults at the node: set at runtime through the real set_parameters service, and at start-up.

At runtime a bad file is refused with a reason naming what is wrong, one log line says so, and the
node keeps planning with its last good model. At start-up without a good checkpoint the node
refuses to start (exit 1, ``cannot start: <reason>``). A malicious pickle payload never runs.
"""
from __future__ import annotations

import os
import pickle
import subprocess

import numpy as np
import pytest
import torch

from metric_planner_ros.core.metric.checkpoint import save_checkpoint, state_checksum
from metric_planner_ros.core.metric.model import MetricNet, ModelConfig
from reliability_support import FUZZ_PARAMS, check_verified_path
from ros_harness import REPO, Harness, executable

TRAIN = np.array([[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]])
NODE = executable('metric_planner_node', 'metric_planner_ros.ros.node')


class Payload:
    """Unpickling this runs a shell command that creates ``marker`` (what an attacker would do)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f'touch {self.marker}',))


def good(tmp_path, name='good.pt', **cfg):
    torch.manual_seed(1)
    return save_checkpoint(MetricNet(ModelConfig(**cfg)), tmp_path / name, meta={'note': 'reliability'})


def bad_checkpoints(tmp_path):
    """name -> (path, a phrase the refusal must contain)."""
    out = {}
    src = good(tmp_path)
    data = src.read_bytes()
    out['missing'] = (tmp_path / 'absent.pt', 'not found')
    (tmp_path / 'truncated.pt').write_bytes(data[: len(data) // 3])
    out['truncated'] = (tmp_path / 'truncated.pt', 'unreadable')
    (tmp_path / 'empty.pt').write_bytes(b'')
    out['empty file'] = (tmp_path / 'empty.pt', 'unreadable')
    (tmp_path / 'junk.pt').write_bytes(os.urandom(4096))
    out['random bytes'] = (tmp_path / 'junk.pt', 'checkpoint ')
    blob = torch.load(src, weights_only=True)
    key = 'encoder.mlp.0.weight'
    tampered = {**blob, 'state_dict': {**blob['state_dict'], key: blob['state_dict'][key] * 1.01}}
    torch.save(tampered, tmp_path / 'tampered.pt')
    out['tampered weights'] = (tmp_path / 'tampered.pt', f'checksum mismatch (stored')
    edited = {**blob, 'config': {**blob['config'], 'h_max': 40.0}}
    torch.save(edited, tmp_path / 'edited.pt')
    out['edited config'] = (tmp_path / 'edited.pt', 'changed: config.h_max')
    small = torch.load(good(tmp_path, 'small.pt', enc_hidden=32), weights_only=True)
    small['config']['enc_hidden'] = 128                       # the tensors no longer fit the config
    small['meta']['sha256'] = state_checksum(small['config'], small['state_dict'])
    torch.save(small, tmp_path / 'shape.pt')
    out['wrong shape'] = (tmp_path / 'shape.pt', 'shape mismatches')
    huge = dict(blob, config={**blob['config'], 'enc_hidden': 1 << 20})
    huge['meta'] = {**blob['meta'], 'sha256': state_checksum(huge['config'], huge['state_dict'])}
    torch.save(huge, tmp_path / 'huge.pt')
    out['config asking for a huge model'] = (tmp_path / 'huge.pt', 'shape mismatches')
    nan = {**blob, 'state_dict': {**blob['state_dict'], key: torch.full_like(blob['state_dict'][key], float('nan'))}}
    nan['meta'] = {**blob['meta'], 'sha256': state_checksum(nan['config'], nan['state_dict'])}
    torch.save(nan, tmp_path / 'nan.pt')
    out['non-finite weights'] = (tmp_path / 'nan.pt', 'non-finite weights')
    torch.save({'weights': torch.zeros(3)}, tmp_path / 'other.pt')
    out['not a checkpoint'] = (tmp_path / 'other.pt', 'expected keys')
    marker = tmp_path / 'PWNED'
    torch.save({'config': {}, 'state_dict': {}, 'meta': Payload(marker)}, tmp_path / 'evil.pt')
    out['malicious pickle in a torch file'] = (tmp_path / 'evil.pt', 'nothing in it was executed')
    (tmp_path / 'evil.pkl').write_bytes(pickle.dumps(Payload(marker)))
    out['malicious raw pickle'] = (tmp_path / 'evil.pkl', 'checkpoint ')
    out['a directory'] = (tmp_path, 'not a regular file')
    out['/dev/zero'] = ('/dev/zero', 'not a regular file')
    return out, marker


@pytest.fixture
def h(ros):
    harness = Harness(**FUZZ_PARAMS)
    yield harness
    alive = harness.thread.is_alive()
    harness.close()
    assert alive


def test_bad_checkpoints_set_at_runtime_are_refused_and_the_node_keeps_its_model(h, tmp_path, capfd):
    cases, marker = bad_checkpoints(tmp_path)
    planner, before = h.node.planner, h.node.snapshot()
    for label, (path, why) in cases.items():
        res = h.set_params(checkpoint=str(path))
        assert len(res) == 1 and not res[0].successful, label
        assert why in res[0].reason and 'keeping the current model' in res[0].reason, (label, res[0].reason)
        assert h.node.planner is planner and h.node.snapshot() == before, label
        assert not marker.exists(), f'{label}: the pickle payload ran'
    err = capfd.readouterr().err
    assert err.count('rejected checkpoint') >= len(cases), err[-3000:]
    path, diag = h.make_plan((-1.0, -1.0), (1.0, 1.0))                # still planning with the last good model
    check_verified_path(path, (-1, -1), (1, 1), TRAIN, (-1.5, 1.5, -1.5, 1.5))
    assert not marker.exists()


def test_a_good_checkpoint_is_taken_and_becomes_the_last_good_state(h, tmp_path):
    rev = h.node.revision
    res = h.set_params(checkpoint=str(good(tmp_path)))
    assert res[0].successful, res[0].reason
    assert h.node.revision == rev + 1 and h.node.planner.meta.get('note') == 'reliability'
    new_planner = h.node.planner
    truncated = tmp_path / 't.pt'
    truncated.write_bytes((tmp_path / 'good.pt').read_bytes()[:100])
    res = h.set_params(checkpoint=str(truncated))
    assert not res[0].successful and str(tmp_path / 'good.pt') in res[0].reason   # names the model it keeps
    assert h.node.planner is new_planner
    path, _ = h.make_plan((-1.0, -1.0), (1.0, 1.0))
    check_verified_path(path, (-1, -1), (1, 1), TRAIN, (-1.5, 1.5, -1.5, 1.5))


def _start(args, timeout=90):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO)] + [p for p in [os.environ.get('PYTHONPATH')] if p]))
    return subprocess.Popen(NODE + ['--ros-args', '-p', 'grid_size:=41'] + args, cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_no_good_checkpoint_at_start_up_means_no_start(ros, tmp_path):
    """Every bad checkpoint (and an over-limit start-up) makes construction fail with the reason ..."""
    from rclpy.parameter import Parameter
    from metric_planner_ros.ros.node import MetricPlannerNode
    cases, marker = bad_checkpoints(tmp_path)
    many = tmp_path / 'many.yaml'
    rows = ', '.join(f'[{x:.3f}, 1.45, 0.002]' for x in np.linspace(-1.4, 1.4, 300))
    many.write_text(f'name: many\nstart: [-1, -1]\ngoal: [1, 1]\nobstacles: [{rows}]\n')
    starts = {label: ({'checkpoint': str(path)}, why) for label, (path, why) in cases.items()}
    starts['too many obstacles'] = ({'default_scene': str(many)}, '300 obstacles, over max_obstacles 256')
    starts['grid over max_grid_cells'] = ({'max_grid_cells': 1000}, 'over max_grid_cells 1000')
    for label, (params, why) in starts.items():
        overrides = [Parameter(k, value=v) for k, v in {**FUZZ_PARAMS, **params}.items()]
        with pytest.raises(Exception) as e:
            MetricPlannerNode(parameter_overrides=overrides).destroy_node()
        assert why in str(e.value), (label, str(e.value))
    assert not marker.exists(), 'the pickle payload ran at start-up'


def test_the_executable_exits_1_with_the_reason(tmp_path):
    """... and the executable turns that into exit 1 with 'cannot start: <reason>' (two real processes)."""
    cases, marker = bad_checkpoints(tmp_path)
    chosen = {k: cases[k] for k in ('tampered weights', 'malicious pickle in a torch file')}
    runs = {label: _start(['-p', f'checkpoint:={path}']) for label, (path, _) in chosen.items()}
    for label, proc in runs.items():
        try:
            out, err = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
            raise AssertionError(f'{label}: the node started (or hung) instead of refusing:\n{err[-2000:]}')
        assert proc.returncode == 1, (label, proc.returncode, err[-2000:])
        assert 'metric_planner: cannot start:' in err and chosen[label][1] in err, (label, err[-2000:])
        assert 'Traceback' not in err, (label, err[-2000:])
    assert not marker.exists(), 'the pickle payload ran at start-up'
