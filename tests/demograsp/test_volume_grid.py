"""Observation and occupancy grids: what a camera saw of a known scene, what a known mesh fills."""

from __future__ import annotations

import numpy as np
import trimesh

from demograsp.volume_grid import FREE, SURFACE, DepthView, GridBox, grid_around, mesh_occupancy, observe


def _wall_view(depth_m: float, size=(64, 48)) -> DepthView:
    w, h = size
    return DepthView(np.full((h, w), depth_m, np.float32), np.eye(4), 50.0, 50.0, w / 2, h / 2)


def test_the_grid_is_centred_on_the_points_with_room_around_them():
    points = np.array([[0.0, 0.0, 0.5], [0.1, 0.02, 0.55]])
    box = grid_around(points, size=16, pad_fraction=0.5, pad_m=0.0)
    assert box.size == 16 and np.isclose(box.edge_m, 0.15)
    centre = np.asarray(box.origin_m) + box.edge_m / 2
    assert np.allclose(centre, [0.05, 0.01, 0.525])
    back = GridBox.from_dict(box.to_dict())
    assert back == box


def test_space_before_a_measured_surface_is_free_and_behind_it_unknown():
    box = GridBox((-0.08, -0.08, 0.3), 0.01, 16)  # z from 0.30 to 0.46 m
    observed = observe(box, np.zeros((0, 3)), [_wall_view(0.38)])
    z = box.origin_m[2] + (np.arange(16) + 0.5) * box.voxel_m
    free_along_z = observed[FREE][8, 8]
    assert free_along_z[z < 0.38 - 0.011].all()  # more than the margin in front: free
    assert not free_along_z[z > 0.38 - 0.01].any()  # at or behind the wall: unknown
    assert observed[SURFACE].sum() == 0


def test_no_reading_carves_nothing_and_observed_surface_is_never_free():
    box = GridBox((-0.08, -0.08, 0.3), 0.01, 16)
    assert observe(box, np.zeros((0, 3)), [_wall_view(0.0)])[FREE].sum() == 0
    point = np.array([[0.0, 0.0, 0.32]])  # in front of the wall: seen, so not free whatever the rays say
    observed = observe(box, point, [_wall_view(0.45)])
    i, j, k = box.cells(point)[0][0]
    assert observed[SURFACE][i, j, k] == 1 and observed[FREE][i, j, k] == 0


def test_a_voxel_at_a_silhouette_is_not_carved_by_the_rays_beside_it():
    """A narrow post 0.4 m away, the wall behind it: the voxels of the post stay unknown."""
    w, h = 64, 48
    depth = np.full((h, w), 0.9, np.float32)
    depth[:, 31:33] = 0.4  # a post two pixels wide (8 mm at 0.4 m, f = 50 px)
    view = DepthView(depth, np.eye(4), 50.0, 50.0, w / 2, h / 2)
    box = GridBox((-0.04, -0.04, 0.36), 0.01, 8)
    observed = observe(box, np.zeros((0, 3)), [view])
    k_post = int((0.405 - 0.36) / 0.01)
    column = observed[FREE][:, 4, k_post]  # voxels at x = -4..4 cm at the post's depth
    assert column[3:5].sum() == 0  # the two around x = 0 hold the post
    assert column[0] == 1 and column[-1] == 1  # beside it, the rays reach the wall: free


def test_a_box_fills_its_own_volume():
    mesh = trimesh.creation.box((0.1, 0.06, 0.04))
    box = grid_around(mesh.vertices, 32)
    occupied = mesh_occupancy(mesh.vertices, mesh.faces, box)
    inner = 0.1 * 0.06 * 0.04 / box.voxel_m**3
    assert inner <= occupied.sum() <= (0.1 + 2 * box.voxel_m) * (0.06 + 2 * box.voxel_m) * 0.06 / box.voxel_m**3


def test_overlapping_pieces_are_filled_as_their_union():
    """Two overlapping boxes in one mesh (as the procedurally made training objects are): parity alone
    would call the overlap empty."""
    a = trimesh.creation.box((0.1, 0.04, 0.04))
    b = trimesh.creation.box((0.04, 0.1, 0.04))
    mesh = trimesh.util.concatenate([a, b])
    box = grid_around(mesh.vertices, 32)
    occupied = mesh_occupancy(mesh.vertices, mesh.faces, box)
    i, j, k = box.cells(np.zeros((1, 3)))[0][0]
    assert occupied[i, j, k]  # the centre lies in both boxes
    assert occupied.sum() >= (0.1 * 0.04 * 0.04 * 2 - 0.04**3) / box.voxel_m**3
