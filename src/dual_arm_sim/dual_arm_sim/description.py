"""Each simulated arm's URDF as ``/<arm>/robot_description`` carries it: its links named as the TF frames.

The simulation's bodies, and so its TF frames, are the URDF's links with the arm's prefix
(``left_panda_link0`` ...). :func:`prefixed_urdf` renames every link (and the joints' parent/child references)
so that RViz's RobotModel or Foxglove draws the arm on the simulation's TF; the joint names stay the URDF's
(``panda_joint1`` ...), which the arm's ``joint_states`` carry. Mesh paths are left as they are.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

__all__ = ['prefixed_urdf']


def prefixed_urdf(urdf_path: str, prefix: str) -> str:
    """The URDF at ``urdf_path`` (XML text) with every link name prefixed by ``prefix``."""
    tree = ET.parse(urdf_path)
    root = tree.getroot()
    for link in root.iter('link'):
        link.set('name', prefix + link.get('name'))
    for joint in root.iter('joint'):
        for tag in ('parent', 'child'):
            element = joint.find(tag)
            if element is not None:
                element.set('link', prefix + element.get('link'))
    return ET.tostring(root, encoding='unicode')
