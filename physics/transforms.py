"""Vectorised rigid-transform helpers (numpy only).

Quaternions are (w, x, y, z), MuJoCo's and Blender's order. Matrices are 4x4 homogeneous
transforms, row-major, acting on column vectors. Every function accepts leading batch
dimensions ``(..., 4)`` / ``(..., 4, 4)``.
"""

import numpy as np

_CROSS_PLUS, _CROSS_MINUS = np.array([5, 6, 1]), np.array([7, 2, 3])


def cross(a, b):
    """Cross products (..., 3) of 3-vectors (..., 3): np.cross's values, in fewer calls.

    Component i is a_j b_k - a_k b_j ((i, j, k) cyclic), read off the outer product a b^T
    (flattened row-major: entry 3 j + k).
    """
    outer = a[..., :, None] * b[..., None, :]
    outer = outer.reshape(outer.shape[:-2] + (9,))
    return outer[..., _CROSS_PLUS] - outer[..., _CROSS_MINUS]


def _shepperd_tables():
    """K = 4 q q^T (Shepperd's method) is linear in a rotation's entries: its ten distinct
    entries (the diagonal, then k01, k02, k03, k12, k13, k23) are ``m9 @ linear + one`` for the
    row-major flattened rotation m9, and ``rows`` picks each of K's rows out of those ten."""
    terms = ({0: 1, 4: 1, 8: 1}, {0: 1, 4: -1, 8: -1}, {0: -1, 4: 1, 8: -1}, {0: -1, 4: -1, 8: 1},
             {7: 1, 5: -1}, {2: 1, 6: -1}, {3: 1, 1: -1}, {1: 1, 3: 1}, {2: 1, 6: 1}, {5: 1, 7: 1})
    linear = np.zeros((9, 10))
    for column, entries in enumerate(terms):
        for entry, sign in entries.items():
            linear[entry, column] = sign
    one = np.array([1.0] * 4 + [0.0] * 6)
    rows = np.array([[0, 4, 5, 6], [4, 1, 7, 8], [5, 7, 2, 9], [6, 8, 9, 3]])
    return linear, one, rows


_K_LINEAR, _K_ONE, _K_ROWS = _shepperd_tables()


def quat_from_matrix(rot):
    """Unit quaternions (..., 4), w >= 0, from rotation matrices (..., 3, 3).

    Shepperd's method: the symmetric matrix K = 4 q q^T is built from the rotation's entries,
    and q is read off K's row of largest diagonal, which keeps full precision everywhere.
    """
    rot = np.asarray(rot, dtype=float)
    k = rot.reshape(-1, 9) @ _K_LINEAR + _K_ONE
    row = k[np.arange(len(k))[:, None], _K_ROWS[k[:, :4].argmax(axis=-1)]]
    norm = np.sqrt((row * row).sum(axis=-1, keepdims=True))
    return (row / np.where(row[:, :1] < 0.0, -norm, norm)).reshape(rot.shape[:-2] + (4,))


def matrix_from_quat(quat):
    """Rotation matrices (..., 3, 3) from quaternions (..., 4) (normalised first)."""
    quat = np.asarray(quat, dtype=float)
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(quat, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


# Hamilton product: component i of a*b is the sum over j of sign[i, j] * a[j] * b[index[i, j]].
_PRODUCT_INDEX = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
_PRODUCT_SIGN = np.array([[1, -1, -1, -1], [1, 1, 1, -1], [1, -1, 1, 1], [1, 1, -1, 1]], float)
_CONJUGATE = np.array([1.0, -1.0, -1.0, -1.0])


def quat_multiply(a, b):
    """Hamilton product a*b of quaternions (..., 4)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return (a[..., None, :] * b[..., _PRODUCT_INDEX] * _PRODUCT_SIGN).sum(axis=-1)


def quat_conjugate(quat):
    """Inverse of unit quaternions (..., 4)."""
    return np.asarray(quat, dtype=float) * _CONJUGATE


def quat_log(quat):
    """Rotation vectors (..., 3), radians, of unit quaternions (..., 4) (shortest arc)."""
    quat = np.asarray(quat, dtype=float)
    quat = quat * np.where(quat[..., :1] < 0.0, -1.0, 1.0)
    vector = quat[..., 1:]
    sin_half = np.sqrt((vector * vector).sum(axis=-1))
    angle = 2.0 * np.arctan2(sin_half, quat[..., 0])
    scale = np.where(sin_half > 1e-12, angle / np.maximum(sin_half, 1e-12), 2.0)
    return vector * scale[..., None]


def quat_exp(rotvec):
    """Unit quaternions (..., 4) of rotation vectors (..., 3), radians."""
    rotvec = np.asarray(rotvec, dtype=float)
    angle = np.sqrt((rotvec * rotvec).sum(axis=-1))
    half = 0.5 * angle
    scale = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-12), 0.5)
    return np.concatenate([np.cos(half)[..., None], rotvec * scale[..., None]], -1)


def quat_angle(a, b):
    """Geodesic angle (...,), radians, between unit quaternions a and b (..., 4)."""
    dot = np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def make_sign_continuous(quats, axis=0):
    """Flip quaternions (frames, ..., 4) along ``axis`` so neighbours have a positive dot.

    q and -q are the same rotation; keys that flip sign make Blender interpolate the long way.
    """
    quats = np.moveaxis(np.array(quats, dtype=float), axis, 0)
    dots = np.sum(quats[1:] * quats[:-1], axis=-1)
    flips = np.cumprod(np.where(dots < 0.0, -1.0, 1.0), axis=0)
    quats[1:] *= flips[..., None]
    return np.moveaxis(quats, 0, axis)


def rigid(rotation, translation):
    """4x4 transforms (..., 4, 4) from rotations (..., 3, 3) and translations (..., 3)."""
    rotation = np.asarray(rotation, dtype=float)
    out = np.zeros(rotation.shape[:-2] + (4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def rigid_inverse(transform):
    """Inverse of rigid transforms (..., 4, 4) (rotation transposed, no scale)."""
    transform = np.asarray(transform, dtype=float)
    rot_t = np.swapaxes(transform[..., :3, :3], -1, -2)
    return rigid(rot_t, -np.einsum("...ij,...j->...i", rot_t, transform[..., :3, 3]))


def quat_nlerp(q0, q1, fraction):
    """Normalised linear blend of unit quaternions q0 -> q1 (..., 4); ``fraction`` broadcasts."""
    q1 = np.where((q0 * q1).sum(-1, keepdims=True) < 0.0, -q1, q1)
    blend = q0 + fraction * (q1 - q0)
    return blend / np.sqrt((blend * blend).sum(-1, keepdims=True))


def rotation_onto(start, end):
    """(3, 3) smallest rotation taking unit vector ``start`` onto unit vector ``end``."""
    axis = np.cross(start, end)
    sine, cosine = np.linalg.norm(axis), float(np.dot(start, end))
    if sine < 1e-12:
        if cosine > 0.0:
            return np.eye(3)
        axis = np.cross(start, np.eye(3)[np.argmin(np.abs(start))])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    axis /= sine
    cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                      [-axis[1], axis[0], 0.0]])
    return np.eye(3) + sine * cross + (1.0 - cosine) * cross @ cross
