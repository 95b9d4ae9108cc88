"""Loading brax's locomotion MJCF models into MuJoCo / MJX, exactly as brax does.

brax 0.14.2 (``brax.io.mjcf.load``) reads each XML, *fuses* every child body that has no
joint into its parent (moving the child's geoms, sites and bodies into the parent frame),
compiles the result with MuJoCo, and reads the optional ``<numeric name="init_qpos">``
as the initial pose. This module repeats those steps without importing brax (its env and
io code is unmaintained); only the XML files are read from brax's installed package.
The fusion is a port of ``brax.io.mjcf._fuse_bodies`` (Apache 2.0), so the compiled
models are identical to brax's (``tests/test_mjx.py`` compares every model field).
"""

from __future__ import annotations

import importlib.util
import pathlib
from xml.etree import ElementTree

import mujoco
import numpy as np


def asset_dir() -> pathlib.Path:
    """Folder of brax's MJCF assets (``brax/envs/assets``) in the installed package."""
    spec = importlib.util.find_spec("brax")
    if spec is None or not spec.submodule_search_locations:
        raise ValueError(
            "The MJX locomotion envs read their MJCF models from the installed 'brax' "
            "package (brax==0.14.2); install it with pip."
        )
    return pathlib.Path(next(iter(spec.submodule_search_locations))) / "envs" / "assets"


def _quat_mul(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions ``(w, x, y, z)``."""
    return np.array(
        [
            u[0] * v[0] - u[1] * v[1] - u[2] * v[2] - u[3] * v[3],
            u[0] * v[1] + u[1] * v[0] + u[2] * v[3] - u[3] * v[2],
            u[0] * v[2] - u[1] * v[3] + u[2] * v[0] + u[3] * v[1],
            u[0] * v[3] + u[1] * v[2] - u[2] * v[1] + u[3] * v[0],
        ]
    )


def _rotate(vec: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Rotate ``vec`` [3] by the unit quaternion ``quat`` [4] (brax's formula, bit for bit)."""
    s, u = quat[0], quat[1:]
    return 2 * (np.dot(u, vec) * u) + (s * s - np.dot(u, u)) * vec + 2 * s * np.cross(u, vec)


def _parse(elem: ElementTree.Element, attr: str, default: str) -> np.ndarray:
    return np.array([float(x) for x in elem.attrib.get(attr, default).split()])


def _offset(elem: ElementTree.Element, parent_pos: np.ndarray, parent_quat: np.ndarray) -> None:
    """Re-express ``elem``'s pose (``pos``/``quat`` or ``fromto``) in its grandparent's frame."""
    quat = _parse(elem, "quat", "1 0 0 0")
    if "fromto" in elem.attrib:
        ends = _parse(elem, "fromto", "0 0 0 0 0 0").reshape(2, 3)
        ends = [parent_pos + _rotate(end, parent_quat) for end in ends]
        elem.attrib["fromto"] = " ".join(f"{x:f}" for x in np.concatenate(ends))
        return
    pos = parent_pos + _rotate(_parse(elem, "pos", "0 0 0"), parent_quat)
    elem.attrib["pos"] = " ".join(f"{x:f}" for x in pos)
    elem.attrib["quat"] = " ".join(f"{x:f}" for x in _quat_mul(parent_quat, quat))


def fuse_bodies(elem: ElementTree.Element) -> None:
    """In place: merge every jointless child ``<body>`` into its parent (as brax does)."""
    for child in list(elem):
        fuse_bodies(child)
        if child.tag != "body":
            continue
        if child.find("joint") is not None or child.find("freejoint") is not None:
            continue
        cpos = _parse(child, "pos", "0 0 0")
        cquat = _parse(child, "quat", "1 0 0 0")
        for grandchild in child:
            # brax offsets only these tags, and only when the child body is translated.
            if grandchild.tag in ("body", "geom", "site", "camera") and (cpos != 0).any():
                _offset(grandchild, cpos, cquat)
            elem.append(grandchild)
        elem.remove(child)


def load_mj_model(xml_name: str) -> mujoco.MjModel:
    """Compile brax's ``envs/assets/<xml_name>`` after fusing jointless bodies."""
    path = asset_dir() / xml_name
    if not path.is_file():
        raise ValueError(f"No MJCF asset {xml_name!r} in {path.parent}")
    root = ElementTree.fromstring(path.read_text())
    fuse_bodies(root)
    return mujoco.MjModel.from_xml_string(ElementTree.tostring(root, encoding="unicode"))


def unbounded_ranges(mj_model: mujoco.MjModel) -> None:
    """In place: ranges that are not enforced become ``(-inf, inf)``, as brax leaves them.

    brax's loader writes these into the MjModel before ``mjx.put_model``; MuJoCo ignores
    the ranges of unlimited joints/actuators, so this only keeps the models identical.
    """
    unlimited = np.array([-np.inf, np.inf])
    mj_model.jnt_range[mj_model.jnt_limited != 1] = unlimited
    mj_model.actuator_ctrlrange[mj_model.actuator_ctrllimited != 1] = unlimited
    mj_model.actuator_forcerange[mj_model.actuator_forcelimited != 1] = unlimited


def init_qpos(mj_model: mujoco.MjModel) -> np.ndarray:
    """brax's initial pose: the ``init_qpos`` custom numeric if present, else ``qpos0``."""
    i = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_NUMERIC, "init_qpos")
    if i < 0:
        return mj_model.qpos0.copy()
    adr, size = mj_model.numeric_adr[i], mj_model.numeric_size[i]
    if size != mj_model.nq:
        raise ValueError(f"init_qpos has {size} values but the model has nq={mj_model.nq}")
    return mj_model.numeric_data[adr : adr + size].copy()


__all__ = ["asset_dir", "fuse_bodies", "init_qpos", "load_mj_model", "unbounded_ranges"]
