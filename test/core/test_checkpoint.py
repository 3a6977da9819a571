import pickle

import pytest
import torch

from metric_planner_ros.core import CheckpointError, MetricNet, MetricPlanner, ModelConfig, default_scene
from metric_planner_ros.core.metric.checkpoint import load_checkpoint, save_checkpoint

OBS = torch.tensor([[0.0, 0.0, 0.3]], dtype=torch.float64)
GOAL = torch.tensor([1.0, 1.0], dtype=torch.float64)
PTS = torch.rand(50, 2, dtype=torch.float64) * 3 - 1.5


def saved(tmp_path, **cfg):
    torch.manual_seed(0)
    m = MetricNet(ModelConfig(**cfg))
    path = save_checkpoint(m, tmp_path / "m.pt", meta={"note": "test"})
    return m, path


def test_checkpoint_rebuilds_its_own_model(tmp_path):
    m, path = saved(tmp_path, frame_heads=False, gating="topk")
    back, meta = load_checkpoint(path)
    assert back.cfg == m.cfg and meta["note"] == "test" and len(meta["sha256"]) == 64
    assert torch.allclose(back.double().metric(OBS, GOAL, PTS), m.double().metric(OBS, GOAL, PTS), rtol=1e-6)
    p = MetricPlanner.load(path)
    assert p.plan(default_scene()).collision_free


def test_missing_file(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt")


def test_truncated_file(tmp_path):
    _, path = saved(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="unreadable"):
        load_checkpoint(path)


def test_tampered_weights_fail_the_checksum(tmp_path):
    _, path = saved(tmp_path)
    blob = torch.load(path, weights_only=True)
    key = next(k for k, v in blob["state_dict"].items() if v.is_floating_point())
    blob["state_dict"][key] = blob["state_dict"][key] + 1e-3
    torch.save(blob, path)
    with pytest.raises(CheckpointError, match="checksum mismatch"):
        load_checkpoint(path)


def test_config_change_fails_the_checksum(tmp_path):
    _, path = saved(tmp_path)
    blob = torch.load(path, weights_only=True)
    blob["config"]["h_max"] = 50.0
    torch.save(blob, path)
    with pytest.raises(CheckpointError, match="checksum mismatch"):
        load_checkpoint(path)


def test_wrong_shape_is_named(tmp_path):
    torch.manual_seed(0)
    small = MetricNet(ModelConfig(enc_hidden=32))
    path = save_checkpoint(small, tmp_path / "s.pt")
    blob = torch.load(path, weights_only=True)
    blob["config"]["enc_hidden"] = 128          # config now disagrees with the tensors
    from metric_planner_ros.core.metric.checkpoint import state_checksum
    blob["meta"]["sha256"] = state_checksum(blob["config"], blob["state_dict"])
    torch.save(blob, path)
    with pytest.raises(CheckpointError, match="encoder.mlp.0.weight"):
        load_checkpoint(path)


def test_unknown_keys_refused(tmp_path):
    path = tmp_path / "x.pt"
    torch.save({"weights": torch.zeros(3)}, path)
    with pytest.raises(CheckpointError, match="expected keys"):
        load_checkpoint(path)


class _Payload:
    def __reduce__(self):
        import os
        return (os.system, (f"touch {self.marker}",))


def test_malicious_pickle_is_not_executed(tmp_path):
    marker = tmp_path / "pwned"
    payload = _Payload()
    payload.marker = marker
    path = tmp_path / "evil.pt"
    torch.save({"config": {}, "state_dict": {}, "meta": payload}, path)   # torch.save pickles the payload
    with pytest.raises(CheckpointError, match="refused"):
        load_checkpoint(path)
    assert not marker.exists()
    # and a plain pickle file (not a torch zip) is refused as well
    raw = tmp_path / "evil.pkl"
    raw.write_bytes(pickle.dumps(payload))
    with pytest.raises(CheckpointError):
        load_checkpoint(raw)
    assert not marker.exists()
    # the payload is live: an unsafe load would have run it (this is what load_checkpoint prevents)
    torch.load(path, weights_only=False)
    assert marker.exists()
