"""The hand fit: the differentiable hand model against the numpy one, distances, and the fit itself."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from demograsp.camera import CameraIntrinsics
from demograsp.errors import InputError
from demograsp.hand import (
    ADULT_HAND,
    FINGER_NAMES,
    forward_kinematics,
    hand_length_m,
    hand_shapes,
    joint_limits,
    link_poses,
)
from demograsp.hand.mesh import hand_mesh
from demograsp.hand.torch_model import TorchHand, box_sdf, capsule_sdf, rodrigues
from teacher.hand_fit import HandFitConfig, HandObservation, Silhouette, _stable_subset, fit_hand
from tests.teacher.hand_observations import keypoint_errors_mm

TARGET_MM = 10.0  # issue 7, part 4: thumb tip, index tip and wrist each within 10 mm


def _random_hands(rng, count):
    model = TorchHand(dtype=torch.float64)
    q = rng.uniform(model.lower.numpy(), model.upper.numpy(), size=(count, 22))
    scale = rng.uniform(0.8, 1.15, count)
    factors = rng.uniform(0.85, 1.2, (count, 5))
    R = rodrigues(torch.as_tensor(rng.normal(size=(count, 3))))
    t = rng.normal(size=(count, 3)) * 0.3
    state = model.forward(R, torch.as_tensor(t), torch.as_tensor(q), torch.as_tensor(scale), torch.as_tensor(factors))
    return model, q, scale, factors, R.numpy(), t, state


def test_torch_kinematics_and_solids_equal_the_numpy_model():
    model, q, scale, factors, R, t, state = _random_hands(np.random.default_rng(3), 4)
    for b in range(len(q)):
        geometry = ADULT_HAND.scaled(scale[b], dict(zip(FINGER_NAMES, factors[b])))
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R[b], t[b]
        joints = dict(zip(model.joint_names, q[b]))
        poses = link_poses(geometry, joints, T)
        for name, pose in poses.items():
            np.testing.assert_allclose(state.links[name][b].numpy(), pose, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(state.keypoints[b].numpy(), forward_kinematics(geometry, joints, T), atol=1e-12)
        shapes = hand_shapes(geometry)
        box = shapes[0]
        np.testing.assert_allclose(state.solids.T_ref_box[b].numpy(), poses["palm"] @ box.T_link_shape, atol=1e-12)
        np.testing.assert_allclose(state.solids.box_half[b].numpy(), np.array(box.size_m) / 2, atol=1e-12)
        for k, shape in enumerate(shapes[1:]):
            a, e = shape.segment_in_link()
            T_link = poses[shape.link]
            np.testing.assert_allclose(
                state.solids.capsule_a[b, k].numpy(), T_link[:3, :3] @ a + T_link[:3, 3], atol=1e-12
            )
            np.testing.assert_allclose(
                state.solids.capsule_b[b, k].numpy(), T_link[:3, :3] @ e + T_link[:3, 3], atol=1e-12
            )
            assert state.solids.capsule_radius[b, k].item() == pytest.approx(shape.size_m[0], abs=1e-12)
            assert state.solids.capsule_links[k] == shape.link


def test_the_numpy_hand_sdf_equals_the_torch_solids():
    from demograsp.hand.mesh import hand_sdf

    model, q, scale, factors, R, t, state = _random_hands(np.random.default_rng(5), 3)
    points = t[:, None, :] + np.random.default_rng(6).normal(scale=0.06, size=(3, 400, 3))
    expected = state.solids.sdf(torch.as_tensor(points)).numpy()
    for b in range(len(q)):
        geometry = ADULT_HAND.scaled(scale[b], dict(zip(FINGER_NAMES, factors[b])))
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R[b], t[b]
        got = hand_sdf(geometry, dict(zip(model.joint_names, q[b])), points[b], T)
        np.testing.assert_allclose(got, expected[b], atol=2e-6)  # the torch box is smoothed by 1e-6 m
    assert (expected < 0).any() and (expected > 0.01).any()  # the points reach inside and far outside


def _posed_fit(T_model_hand: np.ndarray):
    """A HandFit of the adult hand in its natural posture at ``T_model_hand``, as the fit returns one."""
    from teacher.hand_fit import _NATURAL_POSTURE, HandFit

    q = dict(_NATURAL_POSTURE)
    vertices, faces = hand_mesh(ADULT_HAND, q, T_model_hand)
    keypoints = forward_kinematics(ADULT_HAND, q, T_model_hand)
    unit = {name: 1.0 for name in FINGER_NAMES}
    return HandFit(ADULT_HAND, 1.0, unit, q, T_model_hand, keypoints, 0.0, vertices, faces, 0.0, [], 0.0)


def test_object_points_on_the_hand_facing_its_way_are_told_from_the_object_touching_it():
    """Hand pixels fused as object lie on the hand with its normals; the object's own surface faces the other way."""
    import trimesh

    from teacher.hand_fit import inside_hand, on_hand_surface

    T = np.eye(4)
    T[:3, 3] = (0.1, -0.2, 0.5)
    fit = _posed_fit(T)
    mesh = trimesh.Trimesh(fit.mesh_vertices_m, fit.mesh_faces, process=False)
    samples, face = trimesh.sample.sample_surface(mesh, 400, seed=1)
    normals = mesh.face_normals[face]
    # keep samples on the hand's outer surface (not buried in an overlapping solid)
    outer = ~inside_hand(samples + 0.001 * normals, fit, 0.0)
    on, n = samples[outer] + 0.001 * normals[outer], normals[outer]
    far = on + 0.03 * n
    points = np.concatenate([on, on, far])
    point_normals = np.concatenate([n, -n, n])
    flagged = on_hand_surface(points, point_normals, fit, HandFitConfig())
    k = len(on)
    assert k > 100
    assert flagged[:k].mean() > 0.95  # on the hand, facing its way: hand
    assert flagged[k : 2 * k].mean() < 0.05  # facing against it (an object touching it): object
    assert flagged[2 * k :].mean() < 0.05  # 3 cm off (a few land on a neighbouring finger): object
    assert not on_hand_surface(points, point_normals, fit, HandFitConfig(strip_radius_m=0.0)).any()
    palm_centre = T[:3, 3] + T[:3, 0] * 0.04  # inside the palm box
    assert inside_hand(np.array([palm_centre, palm_centre + (0.0, 0.0, 0.2)]), fit, 0.002).tolist() == [True, False]


def test_a_fingertip_is_in_contact_with_an_object_in_front_of_it_not_with_its_own_surface_called_object():
    """Object points on the tip's own surface (hand the segmenter called object) must not pull it as a contact."""
    from teacher.hand_fit import _NATURAL_POSTURE, _TERMS, _Correspondences, _Hypotheses, _Problem, _Stage

    config = HandFitConfig()
    model = TorchHand(dtype=torch.float32)
    q = model.q_tensor(dict(_NATURAL_POSTURE))
    T = np.eye(4)
    T[:3, 3] = (0.0, 0.0, 0.5)
    hyp = _Hypotheses(
        torch.tensor(T[None, :3, :3], dtype=torch.float32),
        torch.tensor(T[None, :3, 3], dtype=torch.float32),
        q,
        torch.zeros(1),
        torch.ones(1, 5),
    )
    with torch.no_grad():
        state = hyp.state(model)
        tip = state.solids.capsule_b[0, 7].double().numpy()  # the index fingertip's cap centre
        radius = float(state.solids.capsule_radius[0, 7])
    rng = np.random.default_rng(0)
    hand_points = rng.normal(size=(200, 3)) * 0.02 + T[:3, 3]
    hand_normals = rng.normal(size=(200, 3))
    # a patch of points round one direction from the tip centre
    u = np.array([0.0, 0.0, -1.0])
    a, b = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    offsets = rng.uniform(-0.004, 0.004, size=(60, 2))
    outcomes = []
    for distance, normal in ((radius, u), (radius + 0.001, -u)):  # on the tip, facing out; an object facing it
        patch = tip + distance * u + offsets[:, :1] * a + offsets[:, 1:] * b
        normals = np.repeat(normal[None], len(patch), axis=0)
        problem = _Problem.build(hand_points, hand_normals, patch, normals, (), config)
        stage = _Stage(1, _TERMS, True, config.coarse_samples, 1.0, True, (0.004, 0.004))
        with torch.no_grad():
            samples = state.solids.surface_samples(*stage.samples)
            masks = (torch.ones(samples.points.shape[:2], dtype=torch.bool),) * 2
            corr = _Correspondences(problem, state, samples, problem.hand, config, stage, masks)
        outcomes.append(float(corr.tip_contact[0, 1]))
    assert outcomes == [0.0, 1.0]


def test_point_to_capsule_and_box_distances_match_hand_computed_values():
    a = torch.tensor([[[0.0, 0.0, 0.0]]], dtype=torch.float64)
    b = torch.tensor([[[0.1, 0.0, 0.0]]], dtype=torch.float64)
    r = torch.tensor([[0.01]], dtype=torch.float64)
    points = torch.tensor(
        [[[0.05, 0.03, 0.0], [0.13, 0.04, 0.0], [0.05, 0.0, 0.005], [-0.02, 0.0, 0.0]]], dtype=torch.float64
    )
    d = capsule_sdf(points, a, b, r)[0, :, 0].numpy()
    # beside the cylinder: 0.03 - r; beyond the b cap: |(0.03, 0.04)| - r; inside: 0.005 - r; behind a: 0.02 - r
    np.testing.assert_allclose(d, [0.02, 0.04, -0.005, 0.01], atol=1e-9)
    T = torch.eye(4, dtype=torch.float64)[None].clone()
    T[0, :3, 3] = torch.tensor([1.0, 0.0, 0.0])
    half = torch.tensor([[0.1, 0.05, 0.02]], dtype=torch.float64)
    box_points = torch.tensor(
        [[[1.2, 0.0, 0.0], [1.13, 0.09, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.015]]], dtype=torch.float64
    )
    np.testing.assert_allclose(box_sdf(box_points, T, half)[0].numpy(), [0.1, 0.05, -0.02, -0.005], atol=1e-6)


def test_surface_samples_lie_on_their_solids_and_the_mesh_covers_the_hand():
    model, q, scale, factors, R, t, state = _random_hands(np.random.default_rng(5), 2)
    samples = state.solids.surface_samples((4, 6), 4)
    own = state.solids.solid_sdf(samples.points)[:, np.arange(samples.points.shape[1]), samples.solid]
    assert own.abs().max().item() < 1e-9
    np.testing.assert_allclose(samples.normals.norm(dim=-1).numpy(), 1.0, atol=1e-9)
    assert samples.tip.sum() == 5 * 7  # every fingertip cap: one 45-degree ring of 6 and the pole
    # the tessellated hand: every vertex on the surface of one of the solids
    geometry = ADULT_HAND.scaled(scale[0], dict(zip(FINGER_NAMES, factors[0])))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R[0], t[0]
    vertices, faces = hand_mesh(geometry, dict(zip(model.joint_names, q[0])), T)
    assert faces.max() < len(vertices) and faces.shape[1] == 3
    sdf = state.solids.solid_sdf(torch.as_tensor(vertices)[None].expand(2, -1, -1))[0].abs().min(-1).values
    assert sdf.max().item() < 1e-9


def test_fit_on_a_recorded_demo_meets_the_keypoint_target(hand_observation):
    observation, truth = hand_observation
    fit = fit_hand(observation)
    errors = keypoint_errors_mm(fit.keypoints_model, truth)
    print("hand fit errors (mm):", {k: round(v, 1) for k, v in errors.items()}, f"{fit.seconds:.1f} s")
    assert errors["thumb_tip"] < TARGET_MM, errors
    assert errors["index_tip"] < TARGET_MM, errors
    assert errors["wrist"] < TARGET_MM, errors
    # the result is self-consistent: keypoints are the geometry's FK, joints within limits
    np.testing.assert_allclose(
        fit.keypoints_model, forward_kinematics(fit.geometry, fit.joint_angles, fit.T_model_hand), atol=1e-12
    )
    limits = joint_limits(fit.geometry)
    assert all(limits[j][0] <= v <= limits[j][1] for j, v in fit.joint_angles.items())
    assert 0.14 <= hand_length_m(fit.geometry) <= 0.23
    assert fit.residual_m < 0.005
    config = HandFitConfig()
    assert len(fit.initialisations) == config.init_rolls * (1 + config.init_tilt_directions)
    assert sum(d.middle_loss is not None for d in fit.initialisations) == config.middle_keep
    assert sum(d.fine_loss is not None for d in fit.initialisations) == config.keep
    assert fit.loss == min(d.fine_loss for d in fit.initialisations if d.fine_loss is not None)
    assert np.isfinite(fit.mesh_vertices_m).all() and fit.mesh_faces.max() < len(fit.mesh_vertices_m)


def test_the_hand_point_subset_keeps_its_points_when_a_few_upstream_are_lost():
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.05, 0.05, size=(4000, 3))
    kept = _stable_subset(points, 1500, seed=0)
    assert len(kept) == 1500 and np.all(np.diff(kept) > 0)
    lost = rng.choice(4000, 20, replace=False)  # a re-run of the fusion loses a few points
    rest = np.delete(points, lost, axis=0)
    again = rest[_stable_subset(rest, 1500, seed=0)]
    shared = len({tuple(p) for p in points[kept]} & {tuple(p) for p in again})
    assert shared >= 1500 - 20  # at most the lost ones are swapped (a random draw by index keeps about half)
    octants = np.bincount(((points[kept] > 0) * [1, 2, 4]).sum(1), minlength=8)
    assert octants.min() > 1500 / 8 * 0.8  # spread over the hand, not clumped
    assert set(_stable_subset(points, 1500, seed=1)) != set(kept)
    assert np.array_equal(_stable_subset(points[:100], 1500, seed=0), np.arange(100))


def _observation(n=200, m=100):
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(n, 3))
    return HandObservation(
        rng.normal(size=(n, 3)) * 0.05, normals, rng.normal(size=(m, 3)) * 0.05, rng.normal(size=(m, 3))
    )


@pytest.mark.parametrize(
    "change, match",
    [
        ({"hand_points_m": np.zeros((0, 3)), "hand_normals": np.zeros((0, 3))}, "hand_points_m has 0 points"),
        ({"hand_points_m": np.full((200, 3), np.nan)}, "hand_points_m holds NaN"),
        ({"object_points_m": np.zeros((0, 3)), "object_normals": np.zeros((0, 3))}, "object_points_m has 0 points"),
        ({"object_normals": np.full((100, 3), np.inf)}, "object_normals holds NaN or infinite"),
        ({"hand_points_m": np.zeros((200, 2))}, r"hand_points_m must be an \(N, 3\) array"),
        ({"hand_normals": np.zeros((10, 3))}, "one normal"),
        ({"object_normals": np.zeros((100, 3))}, "object_normals holds zero-length normals"),
    ],
)
def test_bad_observations_are_input_errors(change, match):
    with pytest.raises(InputError, match=match):
        fit_hand(dataclasses.replace(_observation(), **change))


def test_bad_silhouettes_and_config_are_input_errors():
    k = CameraIntrinsics.from_fov(40, 30, 58.0)
    mask = np.zeros((30, 40), bool)
    mask[10:20, 10:20] = True
    bad_size = Silhouette(mask[:20], mask[:20], k, np.eye(4))
    with pytest.raises(InputError, match="silhouette 0: masks must be"):
        fit_hand(dataclasses.replace(_observation(), silhouettes=(bad_size,)))
    mirrored = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(InputError, match="not a rigid"):
        fit_hand(dataclasses.replace(_observation(), silhouettes=(Silhouette(mask, mask, k, mirrored),)))
    with pytest.raises(InputError, match="hand mask is empty"):
        fit_hand(dataclasses.replace(_observation(), silhouettes=(Silhouette(mask & False, mask, k, np.eye(4)),)))
    with pytest.raises(InputError, match="unknown joints"):
        fit_hand(_observation(), HandFitConfig(natural_posture={"pinky_wiggle": 0.1}))


def test_a_curl_alternative_sets_one_to_all_of_its_fingers_joints():
    from pydantic import ValidationError

    assert HandFitConfig(thumb_curls=((0.0, 0.05),), finger_curls=((0.2,), (0.1, 0.2, 0.3))).thumb_curls == (
        (0.0, 0.05),
    )
    with pytest.raises(ValidationError, match="1 to 4 joint angles"):
        HandFitConfig(thumb_curls=((0.0, 0.1, 0.2, 0.3, 0.4),))
    with pytest.raises(ValidationError, match="1 to 3 joint angles"):
        HandFitConfig(finger_curls=((),))


def test_a_finger_left_in_the_wrong_basin_after_the_fine_stage_is_re_curled(hand_observation):
    import teacher.hand_fit as hf

    observation, truth = hand_observation
    config = HandFitConfig()
    problem = hf._Problem.build(*hf._validate(observation, config), observation.silhouettes, config)
    names = problem.model.joint_names
    q = torch.tensor([[truth.joint_angles[n] for n in names]], dtype=torch.float32)
    thumb = [names.index(n) for n in ("thumb_mcp", "thumb_ip")]
    q[0, thumb] = torch.tensor([1.2, 1.5])  # the thumb curled far past where it held the mug
    T = torch.as_tensor(truth.T_model_hand, dtype=torch.float32)
    hyp = hf._Hypotheses(T[None, :3, :3], T[None, :3, 3], q, torch.zeros(1), torch.ones(1, 5))
    samples = (tuple(config.samples_per_capsule), config.samples_per_box_edge)
    settle = hf._Stage(40, hf._TERMS, True, samples, config.lr_decay, True, (config.robust_m, config.robust_m))
    loss, _ = hf._run_stage(problem, hyp, problem.hand, settle, config)  # a fine stage's end, thumb still curled
    diagnostics = hf.InitDiagnostics("curled thumb", float(loss[0]))

    def thumb_error_mm(h, k):
        return 1000 * float(
            (h.state(problem.model).keypoints[k, 4].detach() - torch.as_tensor(truth.keypoints_model[4])).norm()
        )

    before = thumb_error_mm(hyp, 0)
    out, out_loss, w = hf._final_recurl(problem, hyp, loss, 0, diagnostics, config)
    assert "thumb" in diagnostics.fingers_recurled and float(out_loss[w]) < float(loss[0])
    assert diagnostics.fine_loss == float(out_loss[w])
    assert thumb_error_mm(out, w) < 0.5 * before, (before, thumb_error_mm(out, w))
