"""The observation vector of the lift environments: named slices of one flat Box.

Everything is expressed in the wrist frame (the hand's wrist body) unless said otherwise;
keypoints, object and wrist target come from MuJoCo frame sensors (see
:mod:`semgrasp_env.envs.scene`):

===================  =======  =========================================================
name                 size     content
===================  =======  =========================================================
finger_qpos          F        finger joint angles (rad)
finger_qvel          F        finger joint velocities x 0.1 (rad/s / 10)
finger_error         F        reference minus current finger angles (rad)
keypoint_error       3K       goal keypoints (the reference, attached to the object)
                              minus current keypoints (m)
object_pos           3        object origin (m)
object_rot           6        the object's x and y axes (first two columns of its
                              rotation relative to the wrist)
object_linvel        3        object velocity relative to the wrist (m/s)
object_angvel        3        object angular velocity relative to the wrist (rad/s)
wrist_error          6        scripted wrist target minus wrist position (3, m), rotation
                              from the current to the reference wrist orientation (3,
                              axis-angle, rad)
contacts             L        1 where a hand link touches the object, else 0
phase                4        one-hot phase (approach, close, lift/drop, hold)
phase_progress       1        progress through the phase, [0, 1]
time                 1        episode time / protocol duration, [0, 1]
===================  =======  =========================================================

F: finger DoF (MANO 45), K: keypoints (MANO 21), L: contact links (MANO 16, Shadow 17).

Two opt-in groups follow, in this order, when the env is made with
``include_contact_forces_in_observation=True`` and
``include_previous_action_in_observation=True`` (Gymnasium's ``include_*_in_observation``
style; off by default, so the registered versions keep the layout above):

===================  =======  =========================================================
reference_contacts   L        1 for each link the reference grasp puts within 3 mm of
                              the object (fixed per episode), else 0
contact_forces       L        normal force of each link on the object (sum over its
                              contacts, N / 10, capped at 10)
previous_action      A        the action of the previous step, clipped to [-1, 1]
                              (zeros after reset)
===================  =======  =========================================================

A: the env's actions (MANO 51, Shadow 24).
"""

from __future__ import annotations

__all__ = ["OBSERVATION_KWARGS", "ObservationLayout", "observation_layout"]

#: The lift environments' keyword arguments that add observation groups.
OBSERVATION_KWARGS = (
    "include_contact_forces_in_observation",
    "include_previous_action_in_observation",
)


class ObservationLayout(dict):
    """Mapping of observation field name -> slice, in order; ``size`` is the total length."""

    @property
    def size(self) -> int:
        return max(s.stop for s in self.values())


def observation_layout(
    n_finger: int,
    n_keypoints: int,
    n_links: int,
    *,
    contact_forces: bool = False,
    n_previous_action: int = 0,
) -> ObservationLayout:
    """Return the :class:`ObservationLayout` for a hand of the given sizes.

    Args:
        n_finger: Finger DoF.
        n_keypoints: Keypoints.
        n_links: Contact links.
        contact_forces: Append ``reference_contacts`` and ``contact_forces`` (L each).
        n_previous_action: Append ``previous_action`` of this size (0: not).
    """
    sizes = [
        ("finger_qpos", n_finger),
        ("finger_qvel", n_finger),
        ("finger_error", n_finger),
        ("keypoint_error", 3 * n_keypoints),
        ("object_pos", 3),
        ("object_rot", 6),
        ("object_linvel", 3),
        ("object_angvel", 3),
        ("wrist_error", 6),
        ("contacts", n_links),
        ("phase", 4),
        ("phase_progress", 1),
        ("time", 1),
    ]
    if contact_forces:
        sizes += [("reference_contacts", n_links), ("contact_forces", n_links)]
    if n_previous_action:
        sizes.append(("previous_action", n_previous_action))
    layout = ObservationLayout()
    start = 0
    for name, size in sizes:
        layout[name] = slice(start, start + size)
        start += size
    return layout
