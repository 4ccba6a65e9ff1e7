"""BVH export of a motion on the canonical SMPL skeleton (Blender and most DCC tools import it).

The hierarchy is the SMPL tree with the canonical rest offsets (centimetres, y up, facing +z);
the root carries ``Xposition Yposition Zposition Zrotation Xrotation Yrotation`` and every other
joint ``Zrotation Xrotation Yrotation``: each local rotation matrix is ``Rz(a) Rx(b) Ry(c)``
(intrinsic Z-X-Y Euler angles in degrees, via :mod:`scipy.spatial.transform`). Leaf joints (head,
feet, hands) end in an ``End Site`` continuing their bone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mdot_live.core.motion import Motion
from mdot_live.core.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS, rest_offsets

__all__ = ["BVH_EULER_ORDER", "save_bvh"]

BVH_EULER_ORDER = "ZXY"
_CM = 100.0


def save_bvh(path: str | Path, motion: Motion, *, offsets: np.ndarray | None = None) -> Path:
    """Write ``motion`` as a BVH file (units: centimetres; frame time ``1 / fps``).

    Parameters
    ----------
    path : str or Path
    motion : Motion
        Local rotations ``(T, 24, 3, 3)`` and root translation in metres.
    offsets : array, shape (24, 3), optional
        Rest offsets in metres (the canonical skeleton by default).
    """
    from scipy.spatial.transform import Rotation

    path = Path(path)
    off = rest_offsets() if offsets is None else np.asarray(offsets, dtype=np.float64)
    children = {j: [c for c in range(NUM_JOINTS) if PARENTS[c] == j] for j in range(NUM_JOINTS)}
    lines: list[str] = ["HIERARCHY"]

    def fmt(v: np.ndarray) -> str:
        return " ".join(f"{x:.6f}" for x in v)

    def write(j: int, depth: int) -> None:
        pad = "\t" * depth
        head = "ROOT" if j == 0 else "JOINT"
        lines.append(f"{pad}{head} {JOINT_NAMES[j]}")
        lines.append(pad + "{")
        lines.append(f"{pad}\tOFFSET {fmt(off[j] * _CM if j else np.zeros(3))}")
        if j == 0:
            lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation")
        else:
            lines.append(f"{pad}\tCHANNELS 3 Zrotation Xrotation Yrotation")
        if children[j]:
            for c in children[j]:
                write(c, depth + 1)
        else:
            tip = off[j] / max(np.linalg.norm(off[j]), 1e-9) * 0.05  # a 5 cm stub along the bone
            lines.append(f"{pad}\tEnd Site")
            lines.append(pad + "\t{")
            lines.append(f"{pad}\t\tOFFSET {fmt(tip * _CM)}")
            lines.append(pad + "\t}")
        lines.append(pad + "}")

    write(0, 0)
    order = []  # depth-first order of the channels, as written above

    def visit(j: int) -> None:
        order.append(j)
        for c in children[j]:
            visit(c)

    visit(0)
    t = motion.num_frames
    eul = Rotation.from_matrix(motion.rotations.astype(np.float64).reshape(-1, 3, 3)).as_euler(
        BVH_EULER_ORDER, degrees=True).reshape(t, NUM_JOINTS, 3)
    data = np.concatenate([motion.root_translation.astype(np.float64) * _CM, eul[:, order].reshape(t, -1)], axis=1)
    lines += ["MOTION", f"Frames: {t}", f"Frame Time: {1.0 / motion.fps:.8f}"]
    lines += [" ".join(f"{x:.5f}" for x in row) for row in data]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)
    return path
