"""Pose of a rigid body from three or more tracked markers (Kabsch / SVD fit).

The body frame is defined from a marker template: origin at the markers' centroid,
x towards the first marker, z normal to the plane of the first three markers
(right-handed), y = z × x. The default template is the mean marker layout over the
frames where every marker is visible (a marker never seen in the recording is left
out of the fit).
"""

from __future__ import annotations

import numpy as np

from percussion_gym.errors import DemonstrationError

MIN_MARKERS = 3


def kabsch(template: np.ndarray, observed: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched best-fit rotation R (F, 3, 3) and translation p (F, 3) with
    observed ≈ R @ template + p, over markers of weight 1 (visible) or 0 (hidden).

    template: (K, 3); observed: (F, K, 3) (hidden entries may be NaN); weights: (F, K).
    """
    w = weights[..., None]
    obs = np.where(w > 0, observed, 0.0)
    count = w.sum(axis=1)  # (F, 1)
    obs_centroid = (w * obs).sum(axis=1) / count
    tpl_centroid = (w * template[None]).sum(axis=1) / count
    a = (template[None] - tpl_centroid[:, None]) * w
    b = obs - obs_centroid[:, None]
    h = np.einsum("fki,fkj->fij", a, b)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("fij,fjk->fik", vt.transpose(0, 2, 1), u.transpose(0, 2, 1))))
    fix = np.ones((h.shape[0], 3))
    fix[:, 2] = np.where(d == 0, 1.0, d)
    rotation = np.einsum("fji,fj,fkj->fik", vt, fix, u)
    translation = obs_centroid - np.einsum("fij,fj->fi", rotation, tpl_centroid)
    return rotation, translation


def frame_from_template(template: np.ndarray, where: str) -> np.ndarray:
    """Express a (K, 3) marker layout in its body frame (see module docstring)."""
    centroid = template.mean(axis=0)
    scale = np.abs(template - centroid).max()
    x = template[0] - centroid
    z = np.cross(template[1] - template[0], template[2] - template[0])
    if scale == 0 or np.linalg.norm(x) < 1e-9 * scale or np.linalg.norm(z) < 1e-6 * scale**2:
        raise DemonstrationError(f"{where}: the first three markers are collinear or coincide; cannot define a body frame")
    x /= np.linalg.norm(x)
    z -= x * (z @ x)
    z /= np.linalg.norm(z)
    axes = np.stack([x, np.cross(z, x), z], axis=1)  # columns: body axes in the template frame
    return (template - centroid) @ axes


def default_template(markers: np.ndarray, visible: np.ndarray, where: str) -> np.ndarray:
    """Mean marker layout over fully visible frames, each aligned to the first one."""
    full = np.flatnonzero(visible.all(axis=1))
    if full.size == 0:
        raise DemonstrationError(
            f"{where}: no frame shows all {markers.shape[1]} markers at once; "
            "choose markers that are visible together, or pass template="
        )
    reference = markers[full[0]]
    rotation, translation = kabsch(reference, markers[full], np.ones((full.size, markers.shape[1])))
    aligned = np.einsum("fji,fkj->fki", rotation, markers[full] - translation[:, None])
    return aligned.mean(axis=0)


def _three_collinear(template: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """Frames whose only three visible markers lie (nearly) on a line in the
    template: their rotation about that line is undetermined."""
    out = np.zeros(visible.shape[0], dtype=bool)
    three = np.flatnonzero(visible.sum(axis=1) == 3)
    if three.size == 0:
        return out
    scale = np.abs(template).max()
    picked = template[np.argwhere(visible[three])[:, 1].reshape(-1, 3)]  # (F3, 3, 3)
    area = np.linalg.norm(np.cross(picked[:, 1] - picked[:, 0], picked[:, 2] - picked[:, 0]), axis=1)
    out[three] = area < 1e-6 * scale**2
    return out


def fit_rigid_body(
    markers: np.ndarray,
    visible: np.ndarray,
    *,
    template: np.ndarray | None = None,
    where: str = "markers",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-frame pose from marker positions.

    markers: (F, K, 3) positions (any length unit; the result is in the same unit);
    visible: (F, K) bool. Returns ``(position (F, 3), rotation matrices (F, 3, 3),
    missing (F,))``; a frame with fewer than three visible markers is missing.
    """
    markers = np.asarray(markers, dtype=np.float64)
    visible = np.asarray(visible, dtype=bool) & np.isfinite(markers).all(axis=2)
    if markers.ndim != 3 or markers.shape[2] != 3:
        raise DemonstrationError(f"{where}: expected marker positions of shape (frames, markers, 3), got {markers.shape}")
    if markers.shape[1] < MIN_MARKERS:
        raise DemonstrationError(
            f"{where}: a rigid-body pose needs at least {MIN_MARKERS} markers, got {markers.shape[1]}"
        )
    if template is None:
        seen = visible.any(axis=0)
        if MIN_MARKERS <= seen.sum() < seen.size:  # a marker never seen cannot shape the template: leave it out
            markers, visible = markers[:, seen], visible[:, seen]
    tpl = default_template(markers, visible, where) if template is None else np.asarray(template, float)
    if tpl.shape != markers.shape[1:]:
        raise DemonstrationError(f"{where}: template must have shape {markers.shape[1:]}, got {tpl.shape}")
    tpl = frame_from_template(tpl, where)
    missing = (visible.sum(axis=1) < MIN_MARKERS) | _three_collinear(tpl, visible)
    position = np.full((markers.shape[0], 3), np.nan)
    rotation = np.tile(np.eye(3), (markers.shape[0], 1, 1))
    ok = ~missing
    if ok.any():
        rotation[ok], position[ok] = kabsch(tpl, markers[ok], visible[ok].astype(float))
    return position, rotation, missing
