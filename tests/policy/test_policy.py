"""aina_pipe.policy: vector-neuron equivariance and formula, masking, overfitting, seeded
determinism, resume after interruption, policy files, baselines and metrics."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from aina_pipe.policy.baselines import ade_fde_cm, constant_velocity
from aina_pipe.policy.io import FingertipPolicy, PolicyFileError, load_policy, save_policy
from aina_pipe.policy.model import Normalizer, PointPolicy, PolicyPreset, farthest_point_indices
from aina_pipe.policy.synthetic import ReachDataset
from aina_pipe.policy.training import evaluate, fingertip_loss, train_policy
from aina_pipe.policy.vector_neurons import VNLeakyReLU, VNLinear, VNPointEncoder

torch.set_num_threads(1)  # tiny models: a second thread only adds waiting on a shared machine

TINY = PolicyPreset(name="tiny", n_points=40, vn_channels=8, width=32, layers=1, heads=2, ff_width=64,
                    dropout=0.1, head_hidden=32, object_tokens=16, batch_size=8, lr=3e-3, epochs=3)


def random_rotation(seed: int) -> torch.Tensor:
    q, r = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return torch.tensor(q, dtype=torch.float32)


def rotate(x: torch.Tensor, R: torch.Tensor) -> torch.Tensor:
    """Rotate every 3-vector of a [B, C, 3, ...] feature."""
    return torch.einsum("ij,bcj...->bci...", R, x)


def weights_equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vn_encoder_is_rotation_equivariant(seed):
    torch.manual_seed(seed)
    encoder = VNPointEncoder(history_frames=10, channels=64)
    histories = torch.randn(3, 10, 3, 17)                                  # [B, To, 3, P]
    R = random_rotation(seed)
    with torch.no_grad():
        rotated_out = encoder(rotate(histories, R))
        out_rotated = rotate(encoder(histories), R)
    assert torch.allclose(rotated_out, out_rotated, atol=1e-5, rtol=1e-4)
    # the encoder is not invariant: the check above is not satisfied trivially
    assert not torch.allclose(rotated_out, encoder(histories).detach(), atol=1e-3)


def test_vn_linear_is_channel_mixing_without_bias():
    layer = VNLinear(4, 6)
    x = torch.randn(2, 4, 3, 5)
    expected = np.einsum("oi,bidp->bodp", layer.weight.detach().numpy(), x.numpy())
    assert np.allclose(layer(x).detach().numpy(), expected, atol=1e-6)
    assert [n for n, _ in layer.named_parameters()] == ["weight"]


def test_vn_leaky_relu_matches_numpy_formula():
    torch.manual_seed(0)
    layer = VNLeakyReLU(channels=8, negative_slope=0.2)
    x = torch.randn(4, 8, 3, 11)
    U = layer.direction.weight.detach().numpy().astype(np.float64)
    v = x.numpy().astype(np.float64)
    d = np.einsum("oi,bidp->bodp", U, v)
    s = (v * d).sum(axis=2, keepdims=True)
    expected = 0.2 * v + 0.8 * np.where(s >= 0, v, v - s / ((d * d).sum(axis=2, keepdims=True) + layer.eps) * d)
    assert (s < 0).any() and (s >= 0).any()                                  # both branches used
    assert np.allclose(layer(x).detach().numpy(), expected, atol=1e-5)


def test_masked_points_change_nothing_and_fewer_points_work():
    torch.manual_seed(0)
    model = PointPolicy(TINY).eval()
    batch = torch.utils.data.default_collate([ReachDataset(8, n_points=40, min_points=3)[i] for i in range(3)])
    objects, mask, fingertips = batch["obs_objects"], batch["obs_mask"], batch["obs_fingertips"]
    assert not mask.all() and mask.sum(1).min() < TINY.object_tokens     # fewer real points than tokens
    mask[2] = False                                                        # a window without any object point
    with torch.no_grad():
        out = model(objects, mask, fingertips)
        garbage = objects.clone()
        garbage[~mask[:, None, :].expand_as(objects[..., 0])] = float("nan")
        assert out.shape == (3, TINY.pred_frames, 5, 3) and torch.isfinite(out).all()
        assert torch.equal(model(garbage, mask, fingertips), out)
        moved = objects.clone()
        moved[~mask[:, None, :].expand_as(objects[..., 0])] += 5.0
        assert torch.equal(model(moved, mask, fingertips), out)
        real = objects.clone()
        real[0, :, mask[0].nonzero()[0, 0]] += 0.5                          # a real point does matter
        assert not torch.allclose(model(real, mask, fingertips)[0], out[0])
        # padding slots are ignored: the same real points without padding give the same output
        every_point = PointPolicy(dataclasses.replace(TINY, object_tokens=None)).eval()
        trimmed = objects[:1, :, mask[0]]
        assert torch.allclose(every_point(trimmed, mask[:1, mask[0]], fingertips[:1]),
                              every_point(objects[:1], mask[:1], fingertips[:1]), atol=1e-5)
        blind = PointPolicy(dataclasses.replace(TINY, use_objects=False)).eval()
        assert torch.equal(blind(objects, mask, fingertips), blind(real, mask, fingertips))


def test_farthest_point_sampling_takes_the_extremes_real_points_first():
    # 40 points bunched near the origin, two far ends of a line, 6 absent ones holding NaN
    torch.manual_seed(0)
    points = torch.rand(1, 48, 3) * 0.01
    points[0, 7], points[0, 23] = torch.tensor([1.0, 0.0, 0.0]), torch.tensor([-1.0, 0.0, 0.0])
    mask = torch.ones(1, 48, dtype=torch.bool)
    mask[0, 42:] = False
    points[0, 42:] = float("nan")
    for random_start in (False, True):
        index = farthest_point_indices(points, mask, 4, random_start=random_start)[0].tolist()
        assert {7, 23} <= set(index)                                    # both ends, from any start
    every = farthest_point_indices(points, mask, 48, random_start=True)[0]
    assert sorted(every.tolist()) == list(range(48))                    # each point once
    assert mask[0, every[:42]].all() and not mask[0, every[42:]].any()  # the real points first


def test_farthest_object_sampling_ignores_the_order_of_the_points():
    torch.manual_seed(0)
    batch = torch.utils.data.default_collate([ReachDataset(8, n_points=40)[i] for i in range(2)])
    objects, mask, fingertips = batch["obs_objects"], batch["obs_mask"], batch["obs_fingertips"]
    order = torch.randperm(objects.shape[2])
    outputs = {}
    for sampling in ("random", "farthest"):
        model = PointPolicy(dataclasses.replace(TINY, object_sampling=sampling)).eval()
        with torch.no_grad():
            outputs[sampling] = (model(objects, mask, fingertips),
                                 model(objects[:, :, order], mask[:, order], fingertips))
    assert not torch.allclose(*outputs["random"], atol=1e-5)   # another random subset of the points
    assert torch.allclose(*outputs["farthest"], atol=1e-5)     # the same subset
    with pytest.raises(ValueError, match="object_sampling"):
        dataclasses.replace(TINY, object_sampling="poisson")


def test_normalizer_uses_real_points_only():
    ds = ReachDataset(4, n_points=40, min_points=3)
    normalizer = Normalizer.fit(ds)
    points = []
    for i in range(4):
        s = ds[i]
        points += [s["obs_objects"][:, s["obs_mask"]].reshape(-1, 3), s["obs_fingertips"].reshape(-1, 3),
                   s["target_fingertips"].reshape(-1, 3)]
    points = torch.cat(points).double()
    assert torch.allclose(normalizer.mean.double(), points.mean(0), atol=1e-6)
    assert torch.allclose(normalizer.std.double(), points.std(0, unbiased=False), atol=1e-6)


def test_shape_loss_weighs_the_hand_shape_not_its_place():
    g = torch.Generator().manual_seed(0)
    target = torch.randn(4, 30, 5, 3, generator=g)
    moved = target + torch.randn(4, 30, 1, 3, generator=g)  # the same hand shape elsewhere
    opened = target.clone()
    opened[:, :, 0] -= 0.5  # the thumb away from the fingers: the aperture changed
    plain = torch.nn.functional.mse_loss
    assert fingertip_loss(moved, target, 0.0) == plain(moved, target)
    assert torch.isclose(fingertip_loss(moved, target, 4.0), plain(moved, target))  # a rigid shift: no shape error
    assert fingertip_loss(opened, target, 4.0) > fingertip_loss(opened, target, 0.0) + 0.1
    with pytest.raises(ValueError, match="shape_loss_weight"):
        PolicyPreset(name="x", shape_loss_weight=-1.0)


@pytest.mark.parametrize("anchor", ["fingertip", "centroid"])
def test_residual_offsets_start_from_their_anchor(anchor):
    preset = PolicyPreset(name="x", n_points=8, width=32, layers=1, heads=2, ff_width=32, head_hidden=16,
                          vn_channels=8, residual=True, residual_anchor=anchor)
    model = PointPolicy(preset).eval()
    with torch.no_grad():  # a head that predicts no offset
        model.head[-1].weight.zero_()
        model.head[-1].bias.zero_()
    g = torch.Generator().manual_seed(1)
    tips = torch.randn(2, preset.obs_frames, 5, 3, generator=g)
    out = model(torch.randn(2, preset.obs_frames, 8, 3, generator=g), torch.ones(2, 8, dtype=torch.bool), tips)
    last = tips[:, -1:]
    expected = last if anchor == "fingertip" else last.mean(dim=2, keepdim=True)
    assert torch.allclose(out, expected.expand_as(out))
    with pytest.raises(ValueError, match="residual_anchor"):
        PolicyPreset(name="x", residual_anchor="wrist")


def test_overfits_a_tiny_dataset(tmp_path):
    preset = dataclasses.replace(TINY, dropout=0.0, object_tokens=None, n_points=16)
    ds = ReachDataset(8, n_points=16, seed=3)
    result = train_policy(ds, None, preset=preset, seed=0, checkpoint_dir=tmp_path, max_epochs=200,
                          checkpoint_every_s=math.inf)
    assert result.history[0]["train_loss"] > 0.5 and math.isnan(result.history[0]["val_loss"])
    model = PointPolicy(preset)
    model.load_state_dict(result.weights)
    fit = evaluate(model, Normalizer.from_state(result.normalizer_state), ds)
    assert fit["val_loss"] < 2e-3 and fit["val_ade_cm"] < 1.0


class CountingDataset(torch.utils.data.Dataset):
    """ReachDataset that records set_epoch calls and can fail after ``fail_after`` reads."""

    def __init__(self, length: int, fail_after: int | None = None):
        self.inner = ReachDataset(length, n_points=40, min_points=10, seed=5)
        self.epochs: list[int] = []
        self.reads, self.fail_after = 0, fail_after

    def __len__(self):
        return len(self.inner)

    def set_epoch(self, epoch: int):
        self.epochs.append(epoch)

    def __getitem__(self, i):
        self.reads += 1
        if self.fail_after is not None and self.reads > self.fail_after:
            raise KeyboardInterrupt("simulated kill")
        return self.inner[i]


VAL = ReachDataset(8, n_points=40, min_points=10, seed=6)


def test_same_seed_same_weights_and_set_epoch(tmp_path):
    a_ds = CountingDataset(20)
    a = train_policy(a_ds, VAL, preset=TINY, seed=7, checkpoint_dir=tmp_path / "a", max_epochs=2)
    b = train_policy(CountingDataset(20), VAL, preset=TINY, seed=7, checkpoint_dir=tmp_path / "b", max_epochs=2)
    c = train_policy(CountingDataset(20), VAL, preset=TINY, seed=8, checkpoint_dir=tmp_path / "c", max_epochs=2)
    assert weights_equal(a.weights, b.weights)
    assert not weights_equal(a.weights, c.weights)
    assert a_ds.epochs == [0, 0, 1]                                         # normaliser fit, epoch 0, epoch 1
    assert [h["epoch"] for h in a.history] == [1, 2]


def test_resume_after_interrupt_equals_uninterrupted(tmp_path):
    steps_per_epoch = 3                                                    # 20 windows, batch 8
    reference = train_policy(CountingDataset(20), VAL, preset=TINY, seed=1, checkpoint_dir=tmp_path / "ref",
                             max_epochs=3)
    # killed mid-epoch 2 (after its first step); a checkpoint after every step
    # reads: 1 shape check + 20 normaliser fit + epoch 1, then 11 into epoch 2 (its step 2)
    interrupted = CountingDataset(20, fail_after=1 + 20 + 20 + 11)
    with pytest.raises(KeyboardInterrupt):
        train_policy(interrupted, VAL, preset=TINY, seed=1, checkpoint_dir=tmp_path / "run", max_epochs=3,
                     checkpoint_every_s=0)
    resumed = train_policy(CountingDataset(20), VAL, preset=TINY, seed=1, checkpoint_dir=tmp_path / "run",
                           max_epochs=3)
    assert resumed.resumed_at_epoch == pytest.approx(1 + 1 / steps_per_epoch)
    assert weights_equal(resumed.weights, reference.weights)
    assert [h["train_loss"] for h in resumed.history] == [h["train_loss"] for h in reference.history]

    # killed at an epoch boundary (by the progress callback), checkpoints by time only at the end
    def stop_after_first(epoch, n_epochs, metrics):
        if epoch == 1:
            raise KeyboardInterrupt("simulated kill")
    with pytest.raises(KeyboardInterrupt):
        train_policy(CountingDataset(20), VAL, preset=TINY, seed=1, checkpoint_dir=tmp_path / "edge",
                     max_epochs=3, checkpoint_every_s=0, progress=stop_after_first)
    seen = []
    resumed = train_policy(CountingDataset(20), VAL, preset=TINY, seed=1, checkpoint_dir=tmp_path / "edge",
                           max_epochs=3, progress=lambda e, n, m: seen.append(e))
    assert resumed.resumed_at_epoch == 1 and seen == [1, 2, 3]
    assert weights_equal(resumed.weights, reference.weights)
    # the caller's global RNG is untouched by training
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    train_policy(CountingDataset(20), VAL, preset=TINY, seed=1, checkpoint_dir=tmp_path / "ref", max_epochs=3)
    assert torch.equal(torch.rand(3), expected)


KILLED_RUN = """
import os, signal, sys, torch
from pathlib import Path
sys.path.insert(0, {tests!r})
torch.set_num_threads(1)
import test_policy as t
from aina_pipe.policy.training import train_policy

class Killed(t.CountingDataset):
    def __getitem__(self, i):
        if self.reads == {kill_after}:
            os.kill(os.getpid(), signal.SIGKILL)
        return super().__getitem__(i)

train_policy(Killed(20), t.VAL, preset=t.TINY, seed=1, checkpoint_dir=Path({directory!r}), max_epochs=3,
             checkpoint_every_s=0)
"""


def test_sigkill_mid_epoch_then_resume_equals_uninterrupted(tmp_path):
    import signal
    import subprocess
    import sys
    from pathlib import Path

    reference = train_policy(CountingDataset(20), VAL, preset=TINY, seed=1, checkpoint_dir=tmp_path / "ref",
                             max_epochs=3)
    # reads: 1 shape check + 20 normaliser fit + 2 epochs of 20, then 11 into epoch 3 (its step 2)
    script = KILLED_RUN.format(tests=str(Path(__file__).parent), kill_after=1 + 20 + 40 + 11,
                               directory=str(tmp_path / "run"))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    resumed = train_policy(CountingDataset(20), VAL, preset=TINY, seed=1, checkpoint_dir=tmp_path / "run",
                           max_epochs=3)
    assert resumed.resumed_at_epoch == pytest.approx(2 + 1 / 3)
    assert weights_equal(resumed.weights, reference.weights)


def test_incompatible_or_corrupt_checkpoint_starts_afresh(tmp_path):
    train_policy(CountingDataset(20), VAL, preset=TINY, seed=1, checkpoint_dir=tmp_path / "run", max_epochs=1)
    other = dataclasses.replace(TINY, width=48)
    fresh = train_policy(CountingDataset(20), VAL, preset=other, seed=1, checkpoint_dir=tmp_path / "fresh",
                         max_epochs=1)
    with pytest.warns(RuntimeWarning, match=r"another configuration \(changed: preset.width\)"):
        result = train_policy(CountingDataset(20), VAL, preset=other, seed=1, checkpoint_dir=tmp_path / "run",
                              max_epochs=1)
    assert result.resumed_at_epoch is None and weights_equal(result.weights, fresh.weights)
    (tensor_file,) = (tmp_path / "run").glob("train-state-*.safetensors")
    tensor_file.write_bytes(tensor_file.read_bytes()[:-7] + b"garbage")
    with pytest.warns(RuntimeWarning, match="missing or corrupt"):
        result = train_policy(CountingDataset(20), VAL, preset=other, seed=1, checkpoint_dir=tmp_path / "run",
                              max_epochs=1)
    assert result.resumed_at_epoch is None and weights_equal(result.weights, fresh.weights)


def test_policy_file_round_trip_and_preset_mismatch(tmp_path):
    result = train_policy(CountingDataset(20), VAL, preset=TINY, seed=1, checkpoint_dir=tmp_path / "ck",
                          max_epochs=1)
    path = save_policy(tmp_path / "policy.safetensors", result.weights, result.normalizer_state, TINY,
                       metadata={"task": "toy"})
    assert b"pickle" not in path.read_bytes()[:64]
    model, normalizer, preset, metadata = load_policy(path, expected_preset=TINY)
    assert preset == TINY and metadata == {"task": "toy"}
    policy = FingertipPolicy.from_file(path, expected_preset=TINY, device="cpu")
    sample = VAL[0]
    pred = policy.predict(sample["obs_objects"].numpy(), sample["obs_mask"].numpy(), sample["obs_fingertips"].numpy())
    assert pred.shape == (TINY.pred_frames, 5, 3) and pred.dtype == np.float32
    assert np.array_equal(policy(sample["obs_objects"], sample["obs_mask"], sample["obs_fingertips"]), pred)
    batch = torch.utils.data.default_collate([sample])
    with torch.no_grad():
        direct = normalizer.denormalize(model(normalizer.normalize(batch["obs_objects"]), batch["obs_mask"],
                                              normalizer.normalize(batch["obs_fingertips"])))[0]
    assert np.allclose(pred, direct.numpy(), atol=1e-6)

    with pytest.raises(PolicyFileError, match=r"width: file 32 vs expected 64"):
        load_policy(path, expected_preset=dataclasses.replace(TINY, width=64))
    wrong = dataclasses.replace(TINY, ff_width=96)                           # preset that does not fit the weights
    save_policy(tmp_path / "wrong.safetensors", result.weights, result.normalizer_state, wrong)
    with pytest.raises(PolicyFileError, match="does not fit the architecture"):
        load_policy(tmp_path / "wrong.safetensors")
    (tmp_path / "junk.safetensors").write_bytes(b"not a policy")
    with pytest.raises(PolicyFileError, match="not a safetensors policy file"):
        load_policy(tmp_path / "junk.safetensors")


def test_constant_velocity_is_exact_on_linear_motion_and_metrics():
    rng = np.random.default_rng(0)
    start, velocity = rng.normal(size=(4, 1, 5, 3)), rng.normal(scale=0.02, size=(4, 1, 5, 3))
    frames = np.arange(40).reshape(1, 40, 1, 1)
    track = start + frames * velocity                                     # frames t-10 … t+29
    pred = constant_velocity(track[:, :10], pred_frames=30)
    assert pred.shape == (4, 30, 5, 3)
    assert np.allclose(pred, track[:, 10:], atol=1e-5)
    assert ade_fde_cm(pred, track[:, 10:].astype(np.float32)) == pytest.approx((0.0, 0.0), abs=1e-3)
    shifted = track[:, 10:] + np.array([0.03, 0.0, 0.0])
    shifted[:, -1] += np.array([0.0, 0.04, 0.0])                            # last frame 5 cm off
    ade, fde = ade_fde_cm(track[:, 10:], shifted)
    assert fde == pytest.approx(5.0) and ade == pytest.approx((29 * 3.0 + 5.0) / 30)


def test_contact_error_at_contact_frames_and_at_an_unseen_contact():
    """The error where a target touches the object points; when no target comes within the radius
    (a hook on a handle the cameras do not see), where it comes within 1 cm of the closest approach."""
    from aina_pipe.policy.baselines import contact_error_cm

    objects, mask = np.zeros((1, 2, 3)), np.array([[True, False]])  # one real point at the origin
    target = np.full((1, 3, 5, 3), 0.5)
    target[0, 1, 1] = [0.0, 0.0, 0.02]  # the index touches at frame 1
    pred = target.copy()
    pred[0, 1, 1, 2] += 0.01  # 1 cm high there, 5 cm off where nothing touches
    pred[0, 0, 0, 0] += 0.05
    r = contact_error_cm(pred, target, objects, mask)
    assert r["contacts"] == 1 and abs(r["median_cm"] - 1.0) < 1e-9 and np.allclose(r["bias_cm"], [0, 0, 1])
    target[0, 1, 1] = [0.0, 0.0, 0.045]  # the hook: 4.5 cm from the nearest point, the middle 5 cm
    target[0, 1, 2] = [0.0, 0.0, 0.05]
    pred = target.copy()
    pred[0, 1, 1, 2] += 0.01
    pred[0, 1, 2, 2] += 0.03
    r = contact_error_cm(pred, target, objects, mask)
    assert r["contacts"] == 2 and abs(r["median_cm"] - 2.0) < 1e-9
    assert contact_error_cm(pred, target, objects, np.zeros((1, 2), bool))["contacts"] == 0


def test_contact_error_over_the_first_frames_of_the_plan():
    """``first_frames`` scores only the contacts in the leading predicted frames (the executed chunk)."""
    from aina_pipe.policy.baselines import contact_error_cm, contact_errors, summarize_contact_errors

    objects, mask = np.zeros((1, 1, 3)), np.ones((1, 1), bool)
    target = np.full((1, 4, 5, 3), 0.5)
    target[0, :, 1] = [0.0, 0.0, 0.01]  # the index touches in every frame
    pred = target.copy()
    pred[0, :, 1, 2] += np.array([0.01, 0.01, 0.05, 0.05])  # 1 cm high early, 5 cm late
    errors, frames = contact_errors(pred, target, objects, mask)
    assert list(frames) == [0, 1, 2, 3] and np.allclose(errors[:, 2], [0.01, 0.01, 0.05, 0.05])
    early = contact_error_cm(pred, target, objects, mask, first_frames=2)
    assert early["contacts"] == 2 and np.allclose(early["bias_cm"], [0, 0, 1])
    assert summarize_contact_errors(errors, frames)["bias_cm"] == [0.0, 0.0, 3.0]
    assert summarize_contact_errors(errors, frames, first_frames=0)["contacts"] == 0
