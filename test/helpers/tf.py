"""Reading a TF tree back from tf2_msgs/TFMessage transforms, as a tf2 listener would."""

import numpy as np
from scipy.spatial.transform import Rotation


def matrix_of(transform) -> np.ndarray:
    """The 4x4 pose of a geometry_msgs/TransformStamped's child frame in its parent frame."""
    pose = np.eye(4)
    r, t = transform.transform.rotation, transform.transform.translation
    pose[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
    pose[:3, 3] = t.x, t.y, t.z
    return pose


def pose_in(transforms, root: str, link: str) -> np.ndarray:
    """The pose of `link` in `root`, composed along the tree the transforms make (child -> parent)."""
    by_child = {t.child_frame_id: t for t in transforms}
    pose = np.eye(4)
    while link != root:
        pose, link = matrix_of(by_child[link]) @ pose, by_child[link].header.frame_id
    return pose
