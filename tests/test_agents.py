"""Agent networks, auxiliary losses and the three learners on tiny deterministic nets."""

import copy
import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from torch import nn

from drivex.agents import LEARNERS, make_learner
from drivex.agents.buffer import Transition
from drivex.agents.common import (
    accident_exp_loss,
    autoencoder_loss,
    aux_accident_loss,
    fixation_loss,
    polyak_update,
    scales_to_normalised_point,
)
from drivex.agents.config import AuxLossConfig, NetworkConfig, SACConfig, SLConfig, TD3Config
from drivex.agents.networks import (
    ActorCritic,
    LSTMState,
    StateDecoder,
    StateEncoder,
    reset_lstm_rows,
    zero_lstm_state,
)
from drivex.errors import DrivexError

torch.set_num_threads(1)
TINY = NetworkConfig(dim_state=8, dim_latent=6, hidden=5)
FIXTURES = Path(__file__).parent / "fixtures" / "drive_compat"


def tiny_batch(n=16, seed=0, hidden=5, dim_state=8) -> Transition:
    g = torch.Generator().manual_seed(seed)
    fixation = torch.rand(n, 2, generator=g) * 0.8 + 0.1
    fixation[: n // 4] = 0.0  # some steps without a ground-truth fixation
    is_accident = (torch.arange(n) % 2).float()
    return Transition(
        state=torch.randn(n, dim_state, generator=g), action=torch.rand(n, 3, generator=g) * 2 - 1,
        reward=torch.randn(n, generator=g), next_state=torch.randn(n, dim_state, generator=g),
        done=(torch.arange(n) % 5 == 4).float(),
        lstm_h=torch.randn(n, hidden, generator=g), lstm_c=torch.randn(n, hidden, generator=g),
        next_lstm_h=torch.randn(n, hidden, generator=g), next_lstm_c=torch.randn(n, hidden, generator=g),
        time_s=torch.rand(n, generator=g) * 5,
        toa_s=torch.where(is_accident > 0, torch.tensor(3.0), torch.tensor(-0.2)),
        is_accident=is_accident, next_fixation_xy=fixation,
        committed_s=torch.where(is_accident > 0, torch.tensor(2.0), torch.tensor(0.0)))


def tiny(name, **overrides):
    config = {"td3": TD3Config, "sac": SACConfig, "sl": SLConfig}[name](network=TINY, **overrides)
    return make_learner(name, config)


def params(module: nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def same(a, b) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


# --------------------------------------------------------------------------------------------- networks
def test_encoder_is_tied_and_layer_norms_are_separate():
    net = ActorCritic(TINY)
    assert net.accident.state_encoder.encoder is net.critic.state_encoder.encoder
    assert net.fixation.state_encoder.encoder is net.critic.state_encoder.encoder
    assert net.accident.state_encoder.ln is not net.critic.state_encoder.ln
    shared = {id(p) for p in net.critic.state_encoder.encoder.parameters()}
    assert not shared & {id(p) for p in net.accident.head_parameters()}


def test_policy_state_dict_names_follow_drive():
    manifest = json.loads((FIXTURES / "drive_compat.json").read_text())["sac_policies"]
    net = ActorCritic(NetworkConfig(), gaussian=True)
    assert [[k, list(v.shape)] for k, v in net.accident.state_dict().items()] == manifest["accident_manifest"]
    assert [[k, list(v.shape)] for k, v in net.fixation.state_dict().items()] == manifest["fixation_manifest"]
    deterministic = ActorCritic(NetworkConfig(), gaussian=False)
    assert "log_std_linear.weight" not in deterministic.accident.state_dict()


def test_batch_norm_encoder_variant():
    encoder = StateEncoder(8, 6, batch_norm=True)
    assert sum(isinstance(m, nn.BatchNorm1d) for m in encoder.encoder) == 2
    z = encoder(torch.randn(4, 8))
    assert z.shape == (4, 6) and z.abs().max() <= 1


def test_reset_lstm_rows_zeroes_finished_episodes_only():
    state = LSTMState(torch.ones(3, 2), 2 * torch.ones(3, 2))
    reset = reset_lstm_rows(state, torch.tensor([False, True, False]))
    assert reset.h.tolist() == [[1, 1], [0, 0], [1, 1]]
    assert reset.c.tolist() == [[2, 2], [0, 0], [2, 2]]


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_act_carries_lstm_state(name):
    learner = tiny(name)
    state = torch.randn(3, 8, generator=torch.Generator().manual_seed(1))
    action1, lstm1 = learner.act(state, zero_lstm_state(3, 5), explore=False)
    action2, lstm2 = learner.act(state, lstm1, explore=False)
    assert action1.shape == (3, 3) and lstm1.h.shape == (3, 5)
    assert not torch.equal(action1[:, :1], action2[:, :1])  # the accident head remembers
    assert torch.equal(action1[:, 1:], action2[:, 1:])  # the fixation head has no memory
    again, _ = learner.act(state, zero_lstm_state(3, 5), explore=False)
    assert torch.equal(again, action1)
    noisy, _ = learner.act(state, zero_lstm_state(3, 5), explore=True)
    assert noisy.abs().max() <= 1


# ------------------------------------------------------------------------------------------ aux losses
def test_exp_loss_hand_computed():
    action = torch.tensor([[0.0], [0.0], [0.6]])  # scores 0.5, 0.5, 0.8
    time = torch.tensor([0.0, 1.5, 1.0])
    toa = torch.tensor([3.0, 3.0, -0.2])
    y = torch.tensor([1.0, 1.0, 0.0])
    expected = (math.exp(-2.0) * -math.log(0.5 + 1e-6) + math.exp(-0.5) * -math.log(0.5 + 1e-6)
                - math.log(0.2 + 1e-6)) / 3
    assert accident_exp_loss(action, time, toa, y).item() == pytest.approx(expected, rel=1e-5)


def test_exp_loss_with_a_horizon_trains_early_accident_steps_as_normal_ones():
    action = torch.tensor([[0.0], [0.6], [0.6]])  # scores 0.5, 0.8, 0.8
    time = torch.tensor([0.0, 2.5, 1.0])
    toa = torch.tensor([3.0, 3.0, -0.2])
    y = torch.tensor([1.0, 1.0, 0.0])
    # horizon 1 s: the step at t = 0 (3 s ahead) is a negative of weight 1; t = 2.5 stays a positive
    expected = (-math.log(0.5 + 1e-6) - math.log(0.8 + 1e-6) - math.log(0.2 + 1e-6)) / 3
    assert accident_exp_loss(action, time, toa, y, horizon_s=1.0).item() == pytest.approx(expected, rel=1e-5)
    # a horizon longer than every lead time is DRIVE's loss
    assert accident_exp_loss(action, time, toa, y, horizon_s=5.0).item() == pytest.approx(
        accident_exp_loss(action, time, toa, y).item(), rel=1e-6)
    with pytest.raises(ValueError, match="horizon_s"):
        AuxLossConfig(horizon_s=0.0)


def test_scales_to_point_matches_drive_fixture():
    section = json.loads((FIXTURES / "drive_compat.json").read_text())["scales_to_point"]
    points = scales_to_normalised_point(torch.tensor(section["scales"]), tuple(section["image_shape"]),
                                        tuple(section["input_shape"]))
    h, w = section["input_shape"]
    torch.testing.assert_close(points * torch.tensor([w, h]), torch.tensor(section["points_xy"]), atol=1e-3,
                               rtol=0)


def test_fixation_loss_masks_missing_fixations():
    aux = AuxLossConfig(image_hw=(480, 640), input_hw=(480, 640))  # no padding: point = ((1+sx)/2, (1-sy)/2)
    action = torch.tensor([[0.0, 0.0], [0.0, 0.0], [0.5, 0.5]])
    truth = torch.tensor([[0.5, 0.5], [0.7, 0.5], [0.0, 0.0]])
    assert fixation_loss(action, truth, aux).item() == pytest.approx((0.0 + 0.04) / 2, rel=1e-5)
    assert fixation_loss(action, torch.zeros(3, 2), aux).item() == 0.0


def test_fixation_distance_loss_is_the_pixel_distance_over_the_width_and_pulls_to_the_median():
    aux = AuxLossConfig(image_hw=(480, 640), input_hw=(480, 640), fixation_metric="distance")
    action = torch.tensor([[0.0, 0.0], [0.0, 0.0]])  # the centre (320, 240)
    truth = torch.tensor([[0.5 + 64 / 640, 0.5], [0.5, 0.5 + 48 / 480]])  # 64 px right, 48 px down
    assert fixation_loss(action, truth, aux).item() == pytest.approx((64 + 48) / 2 / 640, rel=1e-4)
    # one point fitted to three gaze targets, two of them together: the distance loss settles on the pair
    # (their geometric median), the squared loss on the mean between them
    targets = torch.tensor([[0.2, 0.5], [0.2, 0.5], [0.8, 0.5]])
    fitted = {}
    for metric in ("squared", "distance"):
        cfg = AuxLossConfig(image_hw=(480, 640), input_hw=(480, 640), fixation_metric=metric)
        scales = torch.zeros(1, 2, requires_grad=True)
        opt = torch.optim.Adam([scales], lr=0.02)
        for _ in range(600):
            opt.zero_grad()
            fixation_loss(scales.expand(3, 2), targets, cfg).backward()
            opt.step()
        fitted[metric] = float(scales_to_normalised_point(scales.detach(), cfg.image_hw, cfg.input_hw)[0, 0])
    assert fitted["squared"] == pytest.approx(0.4, abs=0.01)
    assert fitted["distance"] == pytest.approx(0.2, abs=0.02)
    with pytest.raises(ValueError, match="fixation_metric"):
        AuxLossConfig(fixation_metric="l1")


def test_autoencoder_loss_is_mse_plus_latent_penalty():
    encoder, decoder = StateEncoder(8, 6), StateDecoder(6, 8)
    state = torch.randn(4, 8)
    z = encoder(state)
    expected = ((decoder(z) - state) ** 2).mean() + 1e-2 * (0.5 * (z**2).sum(1)).mean()
    assert autoencoder_loss(encoder, decoder, state, 1e-2).item() == pytest.approx(expected.item(), rel=1e-6)


# ---------------------------------------------------------------------------------------------- polyak
def test_polyak_update_is_exact_and_writes_shared_parameters_once():
    online, target = nn.Linear(3, 2), nn.Linear(3, 2)
    old = params(target)
    polyak_update(target, online, 0.25)
    for new, before, theta in zip(target.parameters(), old, online.parameters(), strict=True):
        torch.testing.assert_close(new, 0.25 * theta + 0.75 * before, rtol=0, atol=1e-7)
    net = ActorCritic(TINY)
    net_target = copy.deepcopy(net)
    assert net_target.accident.state_encoder.encoder is net_target.critic.state_encoder.encoder
    before = net_target.critic.state_encoder.encoder[0].weight.detach().clone()
    polyak_update(net_target, net, 0.5)
    expected = 0.5 * net.critic.state_encoder.encoder[0].weight + 0.5 * before
    torch.testing.assert_close(net_target.critic.state_encoder.encoder[0].weight, expected, rtol=0, atol=1e-7)


# ------------------------------------------------------------------------------------------------- TD3
def test_td3_target_smoothing_is_clipped():
    td3 = tiny("td3", target_noise_std=100.0, target_noise_clip=0.5)
    batch = tiny_batch()
    lstm = LSTMState(batch.next_lstm_h, batch.next_lstm_c)
    clean, _ = td3.target.deterministic(batch.next_state, lstm)
    smoothed = td3.smoothed_target_action(batch.next_state, lstm)
    assert smoothed.abs().max() <= 1.0
    inside = clean.abs() < 0.5  # here clip(a' + eps, -1, 1) cannot bind, so |eps| = 0.5 exactly
    torch.testing.assert_close((smoothed - clean).abs()[inside], torch.full_like(clean[inside], 0.5))


def test_td3_target_uses_minimum_of_twin_critics():
    td3 = tiny("td3", target_noise_std=0.0)
    batch = tiny_batch()
    lstm = LSTMState(batch.next_lstm_h, batch.next_lstm_c)
    for high, low in ((td3.target.critic.q2, 0), (td3.target.critic.q1, 1)):
        with torch.no_grad():
            high[-1].bias += 100.0
        action = td3.smoothed_target_action(batch.next_state, lstm)
        q = td3.target.critic(batch.next_state, action)[low]
        expected = batch.reward + 0.99 * (1 - batch.done) * q
        torch.testing.assert_close(td3.critic_target(batch), expected)
        with torch.no_grad():
            high[-1].bias -= 100.0


def test_td3_actor_and_targets_update_every_second_step():
    td3 = tiny("td3")
    batch = tiny_batch()
    heads = [p for p in td3.accident_optimiser.param_groups[0]["params"]]
    critic, target, actor = params(td3.networks.critic), params(td3.target), [p.detach().clone() for p in heads]
    logs = td3.update(batch)
    assert "losses/actor" not in logs and "losses/critic" in logs
    assert not same(critic, params(td3.networks.critic))
    assert same(target, params(td3.target))
    assert same(actor, heads)
    logs = td3.update(batch)
    assert {"losses/actor", "losses/policy_accident", "losses/policy_fixation", "losses/autoencoder"} <= set(logs)
    assert not same(target, params(td3.target))
    assert not same(actor, heads)


def test_td3_policies_do_not_train_the_shared_encoder():
    td3 = tiny("td3")
    batch = tiny_batch()
    td3._update_actors(batch)
    assert all(p.grad is None for p in td3.networks.critic.state_encoder.encoder.parameters())


@pytest.mark.parametrize("name", ["td3", "sac", "sl"])
def test_gradient_masking_keeps_each_aux_loss_in_its_head(name):
    batch = tiny_batch()
    base = tiny(name)
    stepped = {}
    for beta in (0.0, 50.0):
        learner = copy.deepcopy(base)
        learner.config = replace(learner.config, aux=AuxLossConfig(beta_fixation=beta))
        update = {"td3": "_update_actors", "sac": "_update_actors_and_alpha", "sl": "update"}[name]
        getattr(learner, update)(batch)
        stepped[beta] = (params(learner.networks.accident), params(learner.networks.fixation))
    assert same(stepped[0.0][0], stepped[50.0][0])  # the fixation loss never reaches the accident head
    assert not same(stepped[0.0][1], stepped[50.0][1])


def test_td3_normalised_q_term_does_not_depend_on_the_return_scale():
    """TD3+BC's lambda / mean|Q1|: scaling the critic's output scales Q1 and its mean alike, so the heads'
    gradients stay the same; without normalisation they scale with it."""
    batch = tiny_batch()
    base = tiny("td3", aux=AuxLossConfig(beta_accident=0.0, beta_fixation=0.0))
    grads = {}
    for normalise in (False, True):
        for scale in (1.0, 10.0):
            td3 = copy.deepcopy(base)
            td3.config = replace(td3.config, actor_q_normalise=normalise)
            with torch.no_grad():  # Q -> scale * Q: the critics' last layers times scale
                for q in (td3.networks.critic.q1, td3.networks.critic.q2):
                    q[-1].weight.mul_(scale)
                    q[-1].bias.mul_(scale)
            td3._update_actors(batch)
            heads = td3.accident_optimiser.param_groups[0]["params"]
            grads[normalise, scale] = torch.cat([p.grad.flatten() for p in heads])
    assert torch.allclose(grads[True, 1.0], grads[True, 10.0], rtol=1e-4, atol=1e-7)
    assert torch.allclose(grads[False, 10.0], 10.0 * grads[False, 1.0], rtol=1e-4, atol=1e-7)


def test_exploration_noise_is_annealed():
    td3 = tiny("td3", explore_noise_std=0.1, explore_noise_std_final=0.0)
    assert td3.explore_noise_std == pytest.approx(0.1)
    td3.set_progress(0.5)
    assert td3.explore_noise_std == pytest.approx(0.05)
    td3.set_progress(1.0)
    state = torch.randn(4, 8)
    assert torch.equal(td3.act(state, zero_lstm_state(4, 5), True)[0], td3.act(state, zero_lstm_state(4, 5), False)[0])


# ------------------------------------------------------------------------------------------------- SAC
@pytest.mark.parametrize("target_entropy, direction", [(100.0, 1), (-100.0, -1)])
def test_sac_alpha_moves_toward_target_entropy(target_entropy, direction):
    sac = tiny("sac", target_entropy=target_entropy, lr_alpha=1e-2)
    before = sac.alpha.item()
    for _ in range(3):
        sac._update_actors_and_alpha(tiny_batch())
    assert (sac.alpha.item() - before) * direction > 0


def test_sac_alpha_is_clamped():
    sac = tiny("sac", initial_log_alpha=math.log(1e-6))
    assert sac.alpha.item() == pytest.approx(1e-4)


# ----------------------------------------------------------------------------------------------- resume
@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_state_dict_resumes_exactly(name):
    learner = tiny(name)
    for seed in range(3):
        learner.update(tiny_batch(seed=seed))
    saved = copy.deepcopy(learner.state_dict())
    resumed = tiny(name, seed=123)
    resumed.load_state_dict(saved)
    batch = tiny_batch(seed=7)
    assert learner.update(batch) == resumed.update(batch)
    assert same(params(learner.networks), params(resumed.networks))


def test_make_learner_rejects_unknown_names_and_configs():
    with pytest.raises(DrivexError, match="unknown learner"):
        make_learner("ppo")
    with pytest.raises(DrivexError, match="TD3Config"):
        make_learner("td3", SACConfig())


def test_committed_labels_train_the_shared_manoeuvre_as_normal_steps():
    action = torch.tensor([[0.0], [0.6], [0.6]])  # scores 0.5, 0.8, 0.8
    time = torch.tensor([1.0, 2.5, 1.0])
    toa = torch.tensor([3.0, 3.0, -0.2])
    y = torch.tensor([1.0, 1.0, 0.0])
    committed = torch.tensor([2.0, 2.0, 0.0])  # the accident is committed from t = 2 s on
    # horizon 2.5 s: t = 1 (2 s ahead) is a positive, but a negative once the accident is committed only at 2 s;
    # t = 2.5 stays a positive
    assert accident_exp_loss(action, time, toa, y, 2.5, committed).item() != pytest.approx(
        accident_exp_loss(action, time, toa, y, 2.5).item())
    expected = (-math.log(0.5 + 1e-6) - math.exp(-0.0) * math.log(0.8 + 1e-6) - math.log(0.2 + 1e-6)) / 3
    assert accident_exp_loss(action, time, toa, y, 2.5, committed).item() == pytest.approx(expected, rel=1e-5)
    # committed at 0 (not known, e.g. DADA-2000) changes nothing
    assert accident_exp_loss(action, time, toa, y, 2.5, torch.zeros(3)).item() == pytest.approx(
        accident_exp_loss(action, time, toa, y, 2.5).item(), rel=1e-6)


def test_aux_committed_reads_the_batch_only_when_asked():
    batch = tiny_batch()  # accident clips committed from 2 s on, steps at 0-5 s
    on, off = AuxLossConfig(committed=True), AuxLossConfig()
    action = batch.action[:, :1]
    assert aux_accident_loss(action, batch, off).item() == pytest.approx(
        accident_exp_loss(action, batch.time_s, batch.toa_s, batch.is_accident).item())
    assert aux_accident_loss(action, batch, on).item() == pytest.approx(
        accident_exp_loss(action, batch.time_s, batch.toa_s, batch.is_accident, None, batch.committed_s).item())
    assert aux_accident_loss(action, batch, on).item() != pytest.approx(aux_accident_loss(action, batch, off).item())
